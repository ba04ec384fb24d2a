// Keeps an attempt page's job list current while its jobs wait or run: every two seconds it
// fetches the page again and swaps in the fresh list. When none is waiting or running any
// more it stops and offers to reload the page, which then shows the verdict (it does not
// reload by itself: a comment being typed on the page would be lost).
(function () {
  "use strict";
  var region = document.getElementById("attempt-jobs");
  if (!region || region.getAttribute("data-active") !== "true") {
    return;
  }
  var timer = window.setInterval(function () {
    window.fetch(window.location.href, {credentials: "same-origin", headers: {"Accept": "text/html"}})
      .then(function (response) { return response.ok ? response.text() : null; })
      .then(function (html) {
        if (!html) {
          return;
        }
        var fresh = new DOMParser().parseFromString(html, "text/html").getElementById("attempt-jobs");
        if (!fresh) {
          return;
        }
        region.innerHTML = fresh.innerHTML;
        if (fresh.getAttribute("data-active") !== "true") {
          window.clearInterval(timer);
          var note = document.createElement("p");
          var link = document.createElement("a");
          link.href = window.location.href;
          link.textContent = "Reload the page to see the outcome.";
          note.appendChild(document.createTextNode("The jobs have finished. "));
          note.appendChild(link);
          region.appendChild(note);
        }
      })
      .catch(function () { /* offline for a moment: the next tick tries again */ });
  }, 2000);
}());
