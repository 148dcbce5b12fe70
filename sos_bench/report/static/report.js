// sos-bench report: tabs, sortable tables, trajectory toggles and the depth-frame player.
// Plain DOM code, no library, nothing fetched (pages open from file://).
"use strict";

function setupTabs(root) {
  root.querySelectorAll("[data-tabs]").forEach(function (box) {
    var buttons = box.querySelectorAll(":scope > .tablist > button");
    var panels = box.querySelectorAll(":scope > [data-panel]");
    function select(name) {
      buttons.forEach(function (b) { b.setAttribute("aria-selected", String(b.dataset.tab === name)); });
      panels.forEach(function (p) { p.hidden = p.dataset.panel !== name; });
      box.dataset.selected = name;
      box.dispatchEvent(new CustomEvent("tabchange", { detail: name }));
    }
    buttons.forEach(function (b) { b.addEventListener("click", function () { select(b.dataset.tab); }); });
    var first = box.querySelector(":scope > .tablist > button[aria-selected=true]") || buttons[0];
    if (first) select(first.dataset.tab);
  });
}

function cellValue(cell, numeric) {
  if (!numeric) return cell.textContent.trim().toLowerCase();
  var raw = cell.dataset.value !== undefined ? cell.dataset.value : cell.textContent;
  var v = parseFloat(raw);
  return isNaN(v) ? null : v;
}

function setupSorting(root) {
  root.querySelectorAll("table.sortable").forEach(function (table) {
    var heads = table.querySelectorAll("thead th");
    heads.forEach(function (th, col) {
      th.addEventListener("click", function () {
        var numeric = th.dataset.sortType !== "text";
        var higher = th.dataset.higher !== "0";
        var current = th.getAttribute("aria-sort");
        // first click: best first (numbers) or A-Z (text); a second click reverses
        var descending = current ? current === "ascending" : (numeric && higher);
        heads.forEach(function (h) { h.removeAttribute("aria-sort"); });
        th.setAttribute("aria-sort", descending ? "descending" : "ascending");
        var body = table.tBodies[0];
        var rows = Array.prototype.slice.call(body.rows);
        rows.sort(function (a, b) {
          var x = cellValue(a.cells[col], numeric), y = cellValue(b.cells[col], numeric);
          if (x === null || y === null) return (x === null) - (y === null);  // missing last
          var order = x < y ? -1 : x > y ? 1 : 0;
          return descending ? -order : order;
        });
        rows.forEach(function (r) { body.appendChild(r); });
      });
    });
  });
}

function setupEpisode() {
  var dataNode = document.getElementById("episode-data");
  if (!dataNode || !document.getElementById("depth-frame")) return;
  var data = JSON.parse(dataNode.textContent);
  var box = document.getElementById("episode-modes");
  var svg = document.querySelector(".topdown svg");
  var select = document.getElementById("player-policy");
  var slider = document.getElementById("frame-slider");
  var play = document.getElementById("play");
  var label = document.getElementById("frame-label");
  var status = document.getElementById("player-status");
  var depth = document.getElementById("depth-frame");
  var marker = depth.querySelector(".target");
  var mark = document.querySelector(".timeline .visible-mark");
  var agent = document.getElementById("agent");
  var heading = document.getElementById("agent-heading");
  var player = document.querySelector(".player");
  var scale = depth.clientWidth / data.frame.width;
  var state = { mode: null, run: null, frame: 0, timer: null };

  function hidden(slug) {
    var box = document.querySelector("input[data-toggle-policy='" + slug + "']");
    return box && !box.checked;
  }
  function refreshLines() {
    svg.querySelectorAll("polyline, .seen-mark").forEach(function (line) {
      line.style.display = (line.dataset.mode === state.mode && !hidden(line.dataset.policy)) ? "" : "none";
    });
  }
  function toPixel(x, y) { var t = data.world_to_pixel; return [t[0] * x + t[1], t[2] * y + t[3]]; }
  function show(frame) {
    var run = state.run;
    if (!run) return;
    state.frame = frame;
    slider.value = String(frame);
    label.textContent = "step " + frame + " / " + (run.frames - 1);
    var size = depth.clientWidth;
    depth.style.backgroundPosition = (-(frame % run.columns) * size) + "px " + (-Math.floor(frame / run.columns) * size) + "px";
    var px = run.target_pixel[frame];
    marker.style.display = px ? "block" : "none";
    if (px) { marker.style.top = (px[0] * scale) + "px"; marker.style.left = (px[1] * scale) + "px"; }
    var seen = run.visible !== null && frame >= run.visible;
    marker.classList.toggle("visible", run.visible === frame);
    status.classList.toggle("visible", seen);
    if (run.first_seen) {  // a tour: how many targets have been seen by this frame
      var count = run.first_seen.filter(function (s) { return s >= 0 && s <= frame; }).length;
      status.textContent = count + " of " + run.first_seen.length + " targets seen"
        + (seen ? " (all by step " + run.visible + ")" : run.visible === null ? " (" + run.outcome + ")" : "");
    } else {
      status.textContent = run.visible === null ? run.outcome + " (the target never became visible)"
        : seen ? "target visible (step " + run.visible + ")" : "target not yet visible";
    }
    var pose = run.poses[frame], p = toPixel(pose[0], pose[1]), q = toPixel(pose[0] + 0.4 * Math.cos(pose[2]), pose[1] + 0.4 * Math.sin(pose[2]));
    agent.setAttribute("cx", p[0]); agent.setAttribute("cy", p[1]);
    heading.setAttribute("x1", p[0]); heading.setAttribute("y1", p[1]);
    heading.setAttribute("x2", q[0]); heading.setAttribute("y2", q[1]);
    agent.style.display = heading.style.display = "";
    player.dataset.frame = String(frame);
  }
  function stop() { if (state.timer) { clearInterval(state.timer); state.timer = null; } play.textContent = "Play"; }
  function load(slug) {
    stop();
    var runs = data.modes[state.mode] || {};
    state.run = runs[slug] || null;
    player.dataset.loaded = "0";
    if (!state.run) { status.textContent = "no trajectory in this mode"; return; }
    var run = state.run;
    slider.max = String(run.frames - 1);
    var size = depth.clientWidth;
    var img = new Image();
    img.onload = function () { player.dataset.loaded = "1"; };
    img.onerror = function () { console.error("cannot load depth frames " + run.sprite); };
    img.src = run.sprite;
    depth.style.backgroundImage = "url('" + run.sprite + "')";
    depth.style.backgroundSize = (run.columns * size) + "px " + (Math.ceil(run.frames / run.columns) * size) + "px";
    if (run.visible !== null && run.frames > 1) {
      mark.style.display = "block";
      mark.style.left = (run.visible / (run.frames - 1) * (slider.clientWidth - 12) + 6) + "px";
    } else { mark.style.display = "none"; }
    show(0);
  }
  function fillPolicies() {
    var previous = select.value;
    select.innerHTML = "";
    data.policies.forEach(function (p) {
      if (!(data.modes[state.mode] || {})[p.slug]) return;
      var o = document.createElement("option");
      o.value = p.slug; o.textContent = p.name;
      select.appendChild(o);
    });
    if (previous && (data.modes[state.mode] || {})[previous]) select.value = previous;
    load(select.value);
  }
  box.addEventListener("tabchange", function (e) { state.mode = e.detail; refreshLines(); fillPolicies(); });
  document.querySelectorAll("input[data-toggle-policy]").forEach(function (c) { c.addEventListener("change", refreshLines); });
  select.addEventListener("change", function () { load(select.value); });
  slider.addEventListener("input", function () { stop(); show(parseInt(slider.value, 10)); });
  play.addEventListener("click", function () {
    if (state.timer) { stop(); return; }
    if (!state.run) return;
    if (state.frame >= state.run.frames - 1) show(0);
    play.textContent = "Pause";
    state.timer = setInterval(function () {
      if (state.frame >= state.run.frames - 1) { stop(); return; }
      show(state.frame + 1);
    }, 1000 / data.fps);
  });
  state.mode = box.dataset.selected;
  refreshLines();
  fillPolicies();
}

document.addEventListener("DOMContentLoaded", function () {
  setupTabs(document);
  setupSorting(document);
  setupEpisode();
});
