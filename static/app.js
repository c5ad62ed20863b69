// The study pages' only script. Everything works without it: the scenes
// are SMIL and play at load, and each Replay button restarts its scene by
// itself (begin="….click"). With it:
// - each scene waits, paused at its start, until it is in view, then plays
//   (on a phone the lower options would otherwise be over before the
//   participant scrolls to them);
// - the page says which options have not been played to the end yet;
// - the replays (and, on a test page, which options were played to the
//   end) are counted into the form, in the order shown.
(function () {
  var scenes = Array.prototype.slice.call(document.querySelectorAll("svg.scene"));
  if (!scenes.length) return;
  var replaysField = document.querySelector("input[name=replays]");
  var playedField = document.querySelector("input[name=played]");
  var summary = document.querySelector(".unplayed");
  var canPause = typeof scenes[0].pauseAnimations === "function";
  var state = scenes.map(function (svg) {
    return {
      svg: svg,
      id: svg.id,
      started: false,
      played: false,
      replays: 0,
      status: document.querySelector("[data-status='" + svg.id + "']"),
      letter: svg.id.replace(/^option/, "")
    };
  });

  function save() {
    if (replaysField) {
      // A training page counts its one scene; a test page lists its four.
      replaysField.value = state.length === 1 ? String(state[0].replays)
        : state.map(function (s) { return s.replays; }).join(",");
    }
    if (playedField) {
      playedField.value = state.map(function (s) { return s.played ? "1" : "0"; }).join(",");
    }
    state.forEach(function (s) {
      if (!s.status) return;
      s.status.hidden = false;
      s.status.textContent = s.played ? "Played" : (s.started ? "Playing\u2026" : "Not played yet");
      s.status.className = "play-status" + (s.played ? " done" : "");
    });
    if (summary) {
      var left = state.filter(function (s) { return !s.played; }).map(function (s) { return s.letter; });
      summary.hidden = left.length === 0;
      summary.textContent = left.length === 0 ? "" : (left.length === 1
        ? "Option " + left[0] + " has not been played to the end yet."
        : "Options " + left.slice(0, -1).join(", ") + " and " + left[left.length - 1] +
          " have not been played to the end yet.");
    }
  }

  function start(s) {
    if (s.started) return;
    s.started = true;
    if (canPause) s.svg.unpauseAnimations();
    save();
  }

  state.forEach(function (s) {
    var play = document.getElementById(s.id + "_play");
    if (play) {
      play.addEventListener("endEvent", function () {
        s.played = true;
        save();
      });
    }
    var button = document.getElementById(s.id + "_replay");
    if (button) {
      // The restart itself is SMIL's (the click event); this only counts
      // it, and starts a scene that was still waiting to be seen.
      button.addEventListener("click", function () {
        s.replays += 1;
        start(s);
        save();
      });
    }
  });

  if (canPause && "IntersectionObserver" in window) {
    state.forEach(function (s) {
      s.svg.pauseAnimations();
      s.svg.setCurrentTime(0);
    });
    var seen = new IntersectionObserver(function (entries) {
      entries.forEach(function (e) {
        if (!e.isIntersecting) return;
        var s = state.filter(function (x) { return x.svg === e.target; })[0];
        if (s) {
          start(s);
          seen.unobserve(e.target);
        }
      });
    }, { threshold: 0.6 });
    state.forEach(function (s) { seen.observe(s.svg); });
  } else {
    state.forEach(function (s) { s.started = true; });
  }
  save();
})();
