/* The instructor's monitor (templates/monitor/monitor.html): keeps the server-rendered stations
   table live from /ws/monitor/ (the browser sends nothing).
     {"type": "monitor.state", "stations": [S, ...]}    on connect: every station
     {"type": "monitor.update", "stations": [S, ...]}   only the stations that changed, and of
                                                        them only what changed (merged by id)
   S = {id, name, organisation, state: "offline"|"online"|"busy", last_seen: iso8601|null,
        software_version, attempt: {id, student, assignment, status, status_display, url}|null,
        live: {seq, time_s, time_left_s, stats: {...}, requirements: [...]}|null}
   Rows are merged by id; a station's live figures whose seq is not above the last one seen
   for the same attempt are dropped. The figures, their labels and units, the state words and
   the end form's address come from the table's data-config (live_view.py). */
(function () {
  "use strict";

  var live = window.SOELive;
  var config = live && live.config("monitor-table");
  var table = document.getElementById("monitor-table");
  if (!config || !table) { return; }

  var body = table.tBodies[0];
  var linkElement = document.getElementById("link-state");
  var rowTemplate = document.getElementById("station-row-template");
  var formTemplate = document.getElementById("end-form-template");
  var lastSeq = {};  // station id -> {attempt: id, seq: n}

  function rowOf(id) { return body.querySelector('tr[data-station="' + id + '"]'); }

  function cell(row, name) { return row.querySelector('[data-cell="' + name + '"]'); }

  // Today's times as a clock, older ones with the date: the column stays narrow.
  function localTime(element) {
    var when = new Date(element.getAttribute("datetime"));
    if (isNaN(when.getTime())) { return; }
    var today = when.toDateString() === new Date().toDateString();
    element.textContent = today ? when.toLocaleTimeString() : when.toLocaleString();
    element.title = when.toLocaleString();
  }

  function setLastSeen(row, iso) {
    var target = cell(row, "last_seen");
    target.textContent = "";
    if (!iso) { target.textContent = gettext("never"); return; }
    var time = document.createElement("time");
    time.setAttribute("datetime", iso);
    target.appendChild(time);
    localTime(time);
  }

  function setState(row, state) {
    var target = cell(row, "state");
    target.textContent = "";
    var badge = document.createElement("span");
    badge.className = "badge state-" + (config.state_labels[state] ? state : "offline");
    badge.textContent = config.state_labels[state] || state;
    target.appendChild(badge);
  }

  function setAttempt(row, attempt) {
    var student = cell(row, "student");
    var assignment = cell(row, "assignment");
    assignment.textContent = "";
    if (!attempt) {
      student.textContent = "—";
      assignment.textContent = "—";
      row.removeAttribute("data-attempt");
      return;
    }
    student.textContent = attempt.student;
    var link = document.createElement("a");
    link.href = attempt.url;
    link.textContent = attempt.assignment;
    var status = document.createElement("span");
    status.className = "small muted";
    status.setAttribute("data-cell", "status");
    status.textContent = attempt.status_display;
    assignment.appendChild(link);
    assignment.appendChild(document.createTextNode(" "));
    assignment.appendChild(status);
    row.setAttribute("data-attempt", String(attempt.id));
  }

  function setAction(row, station) {
    var target = cell(row, "action");
    var attempt = station.attempt;
    var form = target.querySelector("form");
    var endable = attempt && config.open_statuses.indexOf(attempt.status) !== -1;
    if (!endable) { if (form) { form.remove(); } return; }
    var action = config.end_url.replace(/\/0\/end\/$/, "/" + attempt.id + "/end/");
    // Keep a form the instructor may be typing in; replace it only for another attempt.
    if (form && form.getAttribute("action") === action) { return; }
    if (form) { form.remove(); }
    var fresh = formTemplate.content.firstElementChild.cloneNode(true);
    fresh.setAttribute("action", action);
    var input = fresh.querySelector("input[name=reason]");
    var label = fresh.querySelector("label");
    input.id = "end-reason-" + station.id;
    label.setAttribute("for", input.id);
    var hidden = fresh.querySelector("button .visually-hidden");
    if (hidden) { hidden.textContent = " " + interpolate(gettext("on %s"), [station.name]); }
    target.appendChild(fresh);
  }

  function setFigures(row, station) {
    var data = station.live;
    var attemptId = station.attempt ? station.attempt.id : null;
    var seen = lastSeq[station.id];
    if (data && typeof data.seq === "number") {
      if (seen && seen.attempt === attemptId && data.seq <= seen.seq) { return; }
      lastSeq[station.id] = { attempt: attemptId, seq: data.seq };
    }
    var stats = (data && data.stats) || {};
    config.figures.forEach(function (figure) {
      var target = row.querySelector('[data-figure="' + figure.key + '"]');
      if (!target) { return; }
      if (!data) { target.textContent = "—"; return; }
      var value = stats[figure.key];
      if ((value === undefined || value === null) && figure.key === config.time_key) { value = data.time_s; }
      target.textContent = live.format(value, figure);
      if (figure.key === config.time_key && typeof data.time_left_s === "number") {
        var left = document.createElement("span");
        left.className = "small muted left";
        left.textContent = interpolate(gettext("%s left"), [live.clock(data.time_left_s)]);
        target.appendChild(left);
      }
    });
  }

  function newRow(station) {
    var row = rowTemplate.content.firstElementChild.cloneNode(true);
    row.setAttribute("data-station", String(station.id));
    var empty = body.querySelector("tr.empty");
    if (empty) { empty.remove(); }
    body.appendChild(row);
    return row;
  }

  // What the socket has said of each station: an update may carry only some fields (the live
  // figures arrive alone, a status change without them), so each is merged into what is known.
  var known = {};

  function applyStation(update) {
    if (!update || update.id === undefined) { return; }
    var station = Object.assign({}, known[update.id] || {}, update);
    if (!station.attempt) { station.live = null; }
    known[update.id] = station;
    if (station.name === undefined) { return; }  // nothing to show until its state is known
    var row = rowOf(station.id) || newRow(station);
    cell(row, "name").textContent = station.name;
    cell(row, "organisation").textContent = station.organisation;
    setState(row, station.state);
    setLastSeen(row, station.last_seen);
    cell(row, "software_version").textContent = station.software_version || "—";
    setAttempt(row, station.attempt);
    setFigures(row, station);
    setAction(row, station);
  }

  function onFrame(frame) {
    if (!Array.isArray(frame.stations)) { return; }
    if (frame.type === "monitor.state") {
      // The whole list: a station not in it is gone from the user's organisations.
      var ids = frame.stations.map(function (s) { return String(s.id); });
      Array.prototype.forEach.call(body.querySelectorAll("tr[data-station]"), function (row) {
        if (ids.indexOf(row.getAttribute("data-station")) === -1) { row.remove(); }
      });
      frame.stations.forEach(applyStation);
    } else if (frame.type === "monitor.update") {
      frame.stations.forEach(applyStation);
    }
  }

  function onState(state, detail) {
    if (state === "open") {
      live.showLink(linkElement, "ok", gettext("live"), gettext("Rows update as the stations report."));
    } else if (state === "connecting") {
      live.showLink(linkElement, "off", gettext("connecting…"));
    } else if (state === "reconnecting") {
      live.showLink(linkElement, "wait", "reconnecting…",
                    (detail > 0 ? interpolate(gettext("Lost the connection; next try in %s s."), [detail]) : gettext("Trying again.")) +
                    " " + gettext("The table may be out of date."));
    } else {
      live.showLink(linkElement, "bad", gettext("not live"), gettext("The server refused the live connection; reload the page."));
    }
  }

  Array.prototype.forEach.call(body.querySelectorAll("time[datetime]"), localTime);
  live.connect(config.socket_path, { onFrame: onFrame, onState: onState });
}());
