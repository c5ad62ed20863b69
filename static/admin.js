// The dashboard works without this script; with it, its numbers refresh
// every five seconds from /admin/api/stats (elements with data-stat).
(function () {
  var cells = document.querySelectorAll("[data-stat]");
  if (!cells.length) return;
  function lookup(stats, key) {
    var parts = key.split(".");
    if (parts.length === 1) return stats[key];
    var mode = stats.modes.filter(function (m) { return m.mode === parts[0]; })[0];
    if (!mode) return undefined;
    if (parts[1] === "total") return mode.totals[parts[2]];
    var line = mode.conditions.filter(function (c) { return c.condition === parts[1]; })[0];
    return line ? line.counts[parts[2]] : undefined;
  }
  function refresh() {
    fetch("/admin/api/stats", { credentials: "same-origin", headers: { Accept: "application/json" } })
      .then(function (r) { return r.ok ? r.json() : null; })
      .then(function (stats) {
        if (!stats) return;
        cells.forEach(function (el) {
          var key = el.getAttribute("data-stat");
          if (key === "paused") return;
          var v = lookup(stats, key);
          if (v !== undefined && v !== null) el.textContent = String(v);
        });
      })
      .catch(function () {});
  }
  setInterval(refresh, 5000);
})();
