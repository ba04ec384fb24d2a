// Keeps a page's list of background jobs current while they wait or run (the element with
// id "job-region": an attempt's verification and report, the records page's exports): every
// two seconds it fetches the page again and swaps in the fresh list. When none is waiting or
// running any more it stops and offers to reload the page, which then shows the outcome (it
// does not reload by itself: what is being typed on the page would be lost).
(function () {
  "use strict";
  var region = document.getElementById("job-region");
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
        var fresh = new DOMParser().parseFromString(html, "text/html").getElementById("job-region");
        if (!fresh) {
          return;
        }
        region.innerHTML = fresh.innerHTML;
        if (fresh.getAttribute("data-active") !== "true") {
          window.clearInterval(timer);
          var note = document.createElement("p");
          var link = document.createElement("a");
          link.href = window.location.href;
          link.textContent = gettext("Reload the page to see the outcome.");
          note.appendChild(document.createTextNode(gettext("The jobs have finished.") + " "));
          note.appendChild(link);
          region.appendChild(note);
        }
      })
      .catch(function () { /* offline for a moment: the next tick tries again */ });
  }, 2000);
}());
