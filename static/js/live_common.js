/* SOE live pages: the socket that reconnects with backoff, and how a live value is printed.
   Shared by attempt_live.js and monitor.js (loaded before them). It names no metric: each page
   gets its figures, labels and units from the server (data-config, assignments/live_view.py). */
(function () {
  "use strict";

  // Refusals that a retry will not change (lms.consumers.CloseCode): stop trying.
  var FINAL_CLOSE_CODES = [4403, 4404];
  // Seconds before each reconnect try; the last one repeats.
  var BACKOFF_S = [1, 2, 4, 8, 15, 30];

  function socketUrl(path) {
    var scheme = window.location.protocol === "https:" ? "wss://" : "ws://";
    return scheme + window.location.host + path;
  }

  /* Open the socket at `path` (same origin: the session cookie authenticates) and keep it open.
     handlers.onFrame(frame): each JSON frame that has a string "type".
     handlers.onState(state, detail): state is "connecting", "open", "reconnecting" (detail:
     seconds until the next try) or "refused" (detail: the close code).
     Returns {stop()}. */
  function connect(path, handlers) {
    var failures = 0;
    var socket = null;
    var timer = null;
    var stopped = false;

    function open() {
      timer = null;
      handlers.onState(failures === 0 ? "connecting" : "reconnecting", 0);
      try {
        socket = new WebSocket(socketUrl(path));
      } catch (error) {
        schedule();
        return;
      }
      socket.onopen = function () { handlers.onState("open", 0); };
      socket.onmessage = function (event) {
        // The backoff starts again only once frames flow: a server that accepts and closes at
        // once must not be hammered.
        failures = 0;
        var frame;
        try { frame = JSON.parse(event.data); } catch (error) { return; }
        if (frame && typeof frame.type === "string") { handlers.onFrame(frame); }
      };
      socket.onclose = function (event) {
        socket = null;
        if (stopped) { return; }
        if (FINAL_CLOSE_CODES.indexOf(event.code) !== -1) {
          stopped = true;
          handlers.onState("refused", event.code);
          return;
        }
        schedule();
      };
    }

    function schedule() {
      var base = BACKOFF_S[Math.min(failures, BACKOFF_S.length - 1)];
      failures += 1;
      // Jitter, so that every open page does not come back in step after a server restart.
      var delay = base * (0.75 + Math.random() * 0.5);
      handlers.onState("reconnecting", Math.max(1, Math.round(delay)));
      timer = window.setTimeout(open, delay * 1000);
    }

    // Back on the network: try now rather than at the end of a long backoff.
    window.addEventListener("online", function () {
      if (timer !== null && !stopped) { window.clearTimeout(timer); open(); }
    });

    open();
    return {
      stop: function () {
        stopped = true;
        if (timer !== null) { window.clearTimeout(timer); }
        if (socket) { socket.close(1000); }
      }
    };
  }

  function pad2(n) { return (n < 10 ? "0" : "") + n; }

  /* Seconds as a clock: 75 -> "1:15", 3725 -> "1:02:05". */
  function clock(seconds) {
    var s = Math.max(0, Math.round(seconds));
    var h = Math.floor(s / 3600);
    var m = Math.floor((s % 3600) / 60);
    var rest = pad2(s % 60);
    return h > 0 ? h + ":" + pad2(m) + ":" + rest : m + ":" + rest;
  }

  /* A value as the server says to print it: display = {unit, scale, decimals, seconds}. */
  function format(value, display) {
    if (value === null || value === undefined || typeof value !== "number" || !isFinite(value)) { return "—"; }
    if (display.seconds) { return clock(value); }
    var text = (value * display.scale).toFixed(display.decimals);
    if (!display.unit) { return text; }
    return display.unit === "°" ? text + display.unit : text + "\u00a0" + display.unit;
  }

  /* The page's configuration: JSON in the data-config attribute of the element `id` (an
     attribute, not a <script> block: the pages carry no inline script of any kind). */
  function config(id) {
    var element = document.getElementById(id);
    var text = element && element.getAttribute("data-config");
    return text ? JSON.parse(text) : null;
  }

  /* Put `text` in an aria-live region so that it is announced even when it repeats. */
  function announce(region, text) {
    if (!region || !text) { return; }
    region.textContent = "";
    window.setTimeout(function () { region.textContent = text; }, 100);
  }

  /* The link indicator: a badge with words (never colour alone) and a short explanation. */
  function showLink(element, kind, words, detail) {
    if (!element) { return; }
    element.textContent = "";
    var badge = document.createElement("span");
    badge.className = "badge link-" + kind;
    badge.textContent = words;
    element.appendChild(badge);
    if (detail) {
      var more = document.createElement("span");
      more.className = "small muted";
      more.textContent = " " + detail;
      element.appendChild(more);
    }
  }

  window.SOELive = { connect: connect, format: format, clock: clock, config: config,
                     announce: announce, showLink: showLink };
}());
