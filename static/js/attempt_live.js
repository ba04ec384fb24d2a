/* The live panel of an attempt page (templates/assignments/attempt_detail.html).

   Listens on /ws/attempts/<id>/ (the browser sends nothing) and renders its frames:
     {"type": "attempt.state", "attempt": A, "live": L | null}   on connect
     {"type": "live", ...L}                                        several times a second
     {"type": "event", "seq", "time_s", "kind", "message"}
     {"type": "attempt.status", "attempt": A}                      when its status changes
   L = {seq, time_s, time_left_s, stats: {key: number|null}, requirements: [{state, value}],
        nozzle, spraying}; L.requirements[i] is the page's requirement i. A frame whose seq is
   not above the last one seen is dropped (after a reconnect frames may come out of order).
   When the status leaves the open ones the page reloads once to show the server's outcome.
   Figures, labels, units and statuses come from the panel's data-config (live_view.py). */
(function () {
  "use strict";

  var live = window.SOELive;
  var config = live && live.config("live-panel");
  if (!config) { return; }

  var EVENTS_SHOWN = 5;
  var STATE_WORDS = { met: "✔ " + gettext("met"), not_yet: "… " + gettext("not yet"), failed: "✘ " + gettext("failed") };
  var STATE_SPOKEN = { met: gettext("met"), not_yet: gettext("not met yet"), failed: gettext("failed") };

  var linkElement = document.getElementById("live-link");
  var announceRegion = document.getElementById("live-announce");
  var requirementRows = document.querySelectorAll("#live-requirements tr[data-index]");
  var eventsList = document.getElementById("live-events");

  var status = config.status;
  var socketState = "connecting";
  var retryIn = 0;
  var refusedCode = null;
  var openedAt = null;
  var lastLiveAt = null;
  var lastLiveSeq = -Infinity;
  var lastEventSeq = -Infinity;
  var requirementStates = [];
  var ended = false;
  var connection = null;

  function isOpen(value) { return config.open_statuses.indexOf(value) !== -1; }

  function renderLink() {
    if (refusedCode !== null) {
      live.showLink(linkElement, "bad", gettext("not live"),
                    refusedCode === 4404 ? gettext("This attempt is not there any more.") : gettext("You may not watch this attempt live."));
    } else if (socketState === "connecting") {
      live.showLink(linkElement, "off", gettext("connecting…"));
    } else if (socketState !== "open") {
      live.showLink(linkElement, "wait", "reconnecting…",
                    retryIn > 0 ? interpolate(gettext("Lost the connection; next try in %s s."), [retryIn]) : gettext("Lost the connection; trying again."));
    } else if (status === config.waiting_status) {
      live.showLink(linkElement, "wait", gettext("live"), gettext("Waiting for the station to start the session."));
    } else {
      var since = Math.max(lastLiveAt || 0, openedAt || 0);
      if (Date.now() - since > config.stale_after_s * 1000) {
        live.showLink(linkElement, "bad", gettext("station offline"), gettext("No data from the station for a while; it may have lost its network."));
      } else {
        live.showLink(linkElement, "ok", gettext("live"));
      }
    }
  }

  function setBadge(cell, state) {
    cell.textContent = "";
    var badge = document.createElement("span");
    badge.className = "badge state-" + (STATE_WORDS[state] ? state : "unknown");
    badge.textContent = STATE_WORDS[state] || gettext("no data yet");
    cell.appendChild(badge);
  }

  function applyLive(frame) {
    if (!frame || typeof frame.seq !== "number" || frame.seq <= lastLiveSeq) { return; }
    lastLiveSeq = frame.seq;
    lastLiveAt = Date.now();
    var stats = frame.stats || {};
    config.figures.forEach(function (figure) {
      var cell = document.querySelector('#live-figures [data-figure="' + figure.key + '"]');
      if (!cell) { return; }
      var value = stats[figure.key];
      if ((value === undefined || value === null) && figure.key === config.time_key) { value = frame.time_s; }
      cell.textContent = live.format(value, figure);
    });
    var left = document.getElementById("live-time-left");
    if (left && config.time_limit_s !== null) {
      left.textContent = typeof frame.time_left_s === "number" ? live.clock(frame.time_left_s) : "—";
    }
    var spraying = document.getElementById("live-spraying");
    if (spraying) { spraying.textContent = frame.spraying ? gettext("on") : gettext("off"); }

    var changes = [];
    (frame.requirements || []).forEach(function (requirement, index) {
      var row = requirementRows[index];
      var described = config.requirements[index];
      if (!row || !described || !requirement) { return; }
      row.querySelector("[data-value]").textContent = live.format(requirement.value, described);
      var previous = requirementStates[index];
      if (previous !== requirement.state) {
        setBadge(row.querySelector("[data-state]"), requirement.state);
        // The first state after loading the page is not news; a change after that is.
        if (previous !== undefined && STATE_SPOKEN[requirement.state]) {
          changes.push(described.text + ": " + STATE_SPOKEN[requirement.state] + ".");
        }
        requirementStates[index] = requirement.state;
      }
    });
    if (changes.length) { live.announce(announceRegion, changes.join(" ")); }
    renderLink();
  }

  function applyEvent(frame) {
    if (typeof frame.seq !== "number" || frame.seq <= lastEventSeq) { return; }
    lastEventSeq = frame.seq;
    var empty = eventsList.querySelector("li.muted");
    if (empty) { empty.remove(); }
    var item = document.createElement("li");
    item.className = "event-" + String(frame.kind || "").replace(/[^a-z_]/g, "");
    var time = document.createElement("span");
    time.className = "muted small";
    time.textContent = (typeof frame.time_s === "number" ? live.clock(frame.time_s) : "") + " ";
    item.appendChild(time);
    item.appendChild(document.createTextNode(String(frame.message || "")));
    eventsList.insertBefore(item, eventsList.firstChild);
    while (eventsList.children.length > EVENTS_SHOWN) { eventsList.removeChild(eventsList.lastChild); }
  }

  function finish(attempt) {
    if (ended) { return; }
    ended = true;
    if (connection) { connection.stop(); }
    var words = interpolate(gettext("The attempt has ended: %s."), [attempt.status_display +
                (attempt.ended_reason ? " (" + attempt.ended_reason + ")" : "")]);
    // Reload once per outcome: if the page still shows it open afterwards, say so instead of
    // reloading again.
    var key = "soe-attempt-" + config.attempt_id + "-reloaded-for";
    var again = false;
    try { again = window.sessionStorage.getItem(key) === attempt.status; } catch (error) { again = true; }
    if (again) {
      live.showLink(linkElement, "off", gettext("ended"), words + " " + gettext("Reload the page to see the result."));
      live.announce(announceRegion, words);
      return;
    }
    try { window.sessionStorage.setItem(key, attempt.status); } catch (error) { /* private mode: reload anyway */ }
    live.showLink(linkElement, "off", gettext("ended"), words + " " + gettext("Loading the result…"));
    live.announce(announceRegion, words + " " + gettext("Loading the result."));
    // Long enough for a screen reader to begin the announcement.
    window.setTimeout(function () { window.location.reload(); }, 1500);
  }

  function applyAttempt(attempt) {
    if (!attempt || typeof attempt.status !== "string") { return; }
    if (attempt.status !== status) {
      var text = document.getElementById("attempt-status");
      if (text) { text.textContent = attempt.status_display; }
      var waiting = document.getElementById("waiting-card");
      if (waiting && attempt.status !== config.waiting_status) { waiting.hidden = true; }
      status = attempt.status;
    }
    if (!isOpen(attempt.status)) { finish(attempt); }
  }

  function onFrame(frame) {
    if (ended) { return; }
    if (frame.type === "attempt.state") {
      applyAttempt(frame.attempt);
      if (!ended && frame.live) { applyLive(frame.live); }
    } else if (frame.type === "live") {
      applyLive(frame);
    } else if (frame.type === "event") {
      applyEvent(frame);
    } else if (frame.type === "attempt.status") {
      applyAttempt(frame.attempt);
    }
    if (!ended) { renderLink(); }
  }

  function onState(state, detail) {
    if (ended) { return; }
    socketState = state;
    if (state === "open") { openedAt = Date.now(); }
    if (state === "reconnecting") { retryIn = detail; }
    if (state === "refused") { refusedCode = detail; }
    renderLink();
  }

  connection = live.connect(config.socket_path, { onFrame: onFrame, onState: onState });
  // The "station offline" check needs a clock: frames stop coming exactly when it matters.
  window.setInterval(function () { if (!ended) { renderLink(); } }, 1000);
}());
