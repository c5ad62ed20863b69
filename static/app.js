// The only script: counts replays into the page's form (the replay itself
// is SMIL, begin="….click", and works without this).
document.querySelectorAll("[data-replay]").forEach(function (button) {
  function replayed() {
    var field = document.querySelector("input[name=replays]");
    if (field) field.value = String(Number(field.value) + 1);
  }
  button.addEventListener("click", replayed);
  button.addEventListener("keydown", function (e) {
    if (e.key === "Enter" || e.key === " ") {
      var svg = button.ownerSVGElement;
      if (svg) { svg.setCurrentTime(0); }
      replayed();
    }
  });
});
