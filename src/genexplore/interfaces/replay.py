"""A trial log as one self-contained replay page (HTML: data and script embedded, nothing
fetched), to scrub through a run in any browser and to send to a colleague.

The page has a time slider and a play button; layers (truth, team map, the predicted map in
the paper's error colours, generative entropy); the robots' paths and the tasks; and the
explored / accuracy curves with a cursor at the current time.  The predicted-map layer follows
the run: it shows the prediction of the latest prediction step at or before the slider's time
(the log keeps every step's prediction, see :mod:`genexplore.mission.log`; a log of older code
has them only at the snapshots, and the page then says which snapshot it shows).

To keep the file small every map is ``uint8`` (entropy quantised to 32 levels of a bit), each
map is stored as its difference from the one before (XOR for the team map and the error
classes: few cells change between two frames), and everything is packed into one zlib stream,
base64-encoded, that the page inflates with the browser's ``DecompressionStream("deflate")``.  The grids are drawn in
the layout of docs/conventions.md: row 0 at the bottom, origin at the lower-left corner of cell
``[0, 0]``.
"""

from __future__ import annotations

import base64
import json
import zlib
from pathlib import Path
from typing import Any

import numpy as np

#: Entropy levels kept (of 0-1 bit): a 32-level colour ramp is all the eye reads on a map.
ENTROPY_LEVELS = 32


def _error_classes(prediction: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Per cell: 0 truth unknown, 1 correct free, 2 correct occupied, 3 wrongly predicted free,
    4 wrongly predicted occupied (:func:`genexplore.world.viz.prediction_error_image`'s classes)."""
    from genexplore.world.grid import FREE, OCCUPIED

    pred = np.asarray(prediction) >= 0.5
    out = np.zeros(truth.shape, dtype=np.uint8)
    occ, free = truth == OCCUPIED, truth == FREE
    out[free & ~pred] = 1
    out[occ & pred] = 2
    out[occ & ~pred] = 3
    out[free & pred] = 4
    return out


def _palettes() -> dict[str, list[list[int]]]:
    from matplotlib import colormaps

    from genexplore.world import viz

    viridis = colormaps["viridis"](np.linspace(0, 1, ENTROPY_LEVELS))[:, :3]
    return {
        "state": viz.STATE_RGB.tolist(),
        "error": [list(viz.UNKNOWN_TRUTH_RGB), list(viz.CORRECT_FREE_RGB),
                  list(viz.CORRECT_OCCUPIED_RGB), list(viz.WRONG_FREE_RGB),
                  list(viz.WRONG_OCCUPIED_RGB)],
        "entropy": np.round(viridis * 255).astype(int).tolist(),
        "robots": [[int(round(c * 255)) for c in rgba[:3]] for rgba in viz.robot_colours(16)],
    }


def replay_data(log) -> tuple[dict[str, Any], bytes]:
    """The page's JSON header and its binary blob (before compression) for a trial log."""
    from genexplore.interfaces.mcap import map_steps

    steps = map_steps(log)
    cells = np.stack([c for _, c, _ in steps]).astype(np.uint8)
    ent = np.stack([np.clip(np.round(e * (ENTROPY_LEVELS - 1)), 0, ENTROPY_LEVELS - 1)
                    for _, _, e in steps]).astype(np.uint8)
    # differences from the previous map: mostly zeros, which deflate packs to almost nothing
    cells_d = cells.copy()
    cells_d[1:] ^= cells[:-1]
    ent_d = ent.copy()
    ent_d[1:] -= ent[:-1]  # uint8 wrap-around; the page adds them back modulo 256
    snaps = list(log.snapshots.values())
    truth = np.asarray(log.truth, dtype=np.uint8)
    pred_times, pred_maps = log.prediction_steps()
    # q >= 128 exactly where the probability is >= 0.5 (mission.log's quantisation)
    errors = np.stack([_error_classes(q >= 128, truth) for q in pred_maps]) if len(pred_maps) else \
        np.zeros((0,) + truth.shape, dtype=np.uint8)
    errors_d = errors.copy()
    errors_d[1:] ^= errors[:-1]
    traj = np.asarray(log.trajectory_m, dtype=np.float32)
    parts = {"truth": truth, "cells": cells_d, "entropy": ent_d, "errors": errors_d,
             "trajectory": traj}
    blob, index, offset = [], {}, 0
    for name, arr in parts.items():
        raw = np.ascontiguousarray(arr).tobytes()
        pad = (-offset) % 4  # float32 views need 4-byte alignment
        blob.append(b"\0" * pad)
        offset += pad
        index[name] = {"offset": offset, "length": len(raw), "shape": list(arr.shape),
                       "dtype": "float32" if arr.dtype == np.float32 else "uint8"}
        blob.append(raw)
        offset += len(raw)
    series = log.series
    curves = {c: [round(float(v), 5) if np.isfinite(v) else None for v in series[c]] for c in
              ("time_s", "explored", "pred_acc_observable", "obs_acc_observable") if c in series}
    tasks = [{"time_s": float(s["time_s"]),
              "xy": np.round(np.asarray(s["tasks_m"], dtype=np.float64).reshape(-1, 2), 2).tolist()}
             for s in snaps]
    h, w = truth.shape
    header = {
        "title": f"{getattr(log.config, 'reward', '')} · predictor {log.meta.get('predictor', '?')}",
        "width": int(w), "height": int(h), "resolution_m": log.resolution_m,
        "origin_m": list(log.origin_m), "n_robots": int(traj.shape[1]),
        "trajectory_time_s": [round(float(t), 4) for t in log.trajectory_time_s],
        "map_time_s": [round(t, 4) for t, _, _ in steps],
        "snapshot_time_s": [float(s["time_s"]) for s in snaps],
        "prediction_time_s": [round(float(t), 4) for t in pred_times],
        "every_step_prediction": log.predictions is not None,
        "entropy_levels": ENTROPY_LEVELS, "curves": curves, "tasks": tasks,
        "palettes": _palettes(), "index": index,
    }
    return header, b"".join(blob)


def write_replay(log_or_dir, out: str | Path) -> Path:
    """Write the replay page of a trial log (a :class:`~genexplore.mission.TrialLog` or its
    folder) to ``out`` (atomically); returns ``out``."""
    from genexplore.interfaces.mcap import output_file
    from genexplore.mission.log import TrialLog, validate_log

    log = validate_log(log_or_dir) if isinstance(log_or_dir, TrialLog) else TrialLog.load(log_or_dir)
    header, blob = replay_data(log)
    packed = base64.b64encode(zlib.compress(blob, 9)).decode("ascii")
    page = (_TEMPLATE.replace("__TITLE__", _html_escape(header["title"]))
            .replace("__HEADER__", json.dumps(header, separators=(",", ":"), allow_nan=False).replace("</", "<\\/"))
            .replace("__BLOB__", packed))
    out = Path(out)
    with output_file(out, "replay page") as tmp:
        tmp.write_text(page, encoding="utf-8")
    return out


def _html_escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


_TEMPLATE = r"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>genexplore replay: __TITLE__</title>
<style>
body{font:14px system-ui,sans-serif;margin:12px;background:#fafafa;color:#222}
#wrap{display:flex;flex-wrap:wrap;gap:16px;align-items:flex-start}
canvas{background:#fff;border:1px solid #ccc}
#map{image-rendering:pixelated}
.bar{display:flex;gap:10px;align-items:center;margin:8px 0;flex-wrap:wrap}
#slider{width:420px}
#time{font-variant-numeric:tabular-nums;min-width:10em}
.legend span{display:inline-block;width:12px;height:12px;border:1px solid #999;margin:0 3px -2px 8px}
</style></head><body>
<h3 style="margin:4px 0">genexplore replay: __TITLE__</h3>
<div class="bar">
 <button id="play" type="button">&#9654; play</button>
 <input id="slider" type="range" min="0" max="0" value="0" step="1" aria-label="time">
 <span id="time">t = 0.0 s</span>
</div>
<div class="bar" id="layers">
 layer:
 <label><input type="radio" name="layer" value="truth"> truth</label>
 <label><input type="radio" name="layer" value="team" checked> team map</label>
 <label><input type="radio" name="layer" value="pred"> predicted map (errors)</label>
 <label><input type="radio" name="layer" value="entropy"> generative entropy</label>
 <label><input type="checkbox" id="showpaths" checked> paths</label>
 <label><input type="checkbox" id="showtasks" checked> tasks</label>
</div>
<div class="legend" id="legend"></div>
<div id="wrap">
 <canvas id="map" width="600" height="600"></canvas>
 <div><canvas id="curves" width="440" height="300"></canvas><div id="info"></div></div>
</div>
<script id="header" type="application/json">__HEADER__</script>
<script id="blob" type="text/plain">__BLOB__</script>
<script>
"use strict";
const H = JSON.parse(document.getElementById("header").textContent);
async function inflate(b64) {
  const bin = atob(b64.trim());
  const bytes = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
  const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("deflate"));
  return new Uint8Array(await new Response(stream).arrayBuffer());
}
function view(buf, name) {
  const e = H.index[name];
  return e.dtype === "float32" ? new Float32Array(buf.buffer, e.offset, e.length / 4)
                               : new Uint8Array(buf.buffer, e.offset, e.length);
}
function bisect(arr, t) {  // last index with arr[i] <= t, or -1
  let lo = 0, hi = arr.length;
  while (lo < hi) { const m = (lo + hi) >> 1; if (arr[m] <= t + 1e-9) lo = m + 1; else hi = m; }
  return lo - 1;
}
(async function main() {
  const buf = await inflate(document.getElementById("blob").textContent);
  const W = H.width, Hh = H.height, N = W * Hh, R = H.n_robots;
  const truth = view(buf, "truth"), traj = view(buf, "trajectory");
  // undo the frame differences once: cells by XOR, entropy by addition modulo 256
  const nMaps = H.map_time_s.length;
  const cells = new Uint8Array(view(buf, "cells")), ent = new Uint8Array(view(buf, "entropy"));
  for (let k = 1; k < nMaps; k++) {
    const a = k * N, b = (k - 1) * N;
    for (let i = 0; i < N; i++) { cells[a + i] ^= cells[b + i]; ent[a + i] = (ent[a + i] + ent[b + i]) & 255; }
  }
  const errors = new Uint8Array(view(buf, "errors")), nPred = H.prediction_time_s.length;
  for (let k = 1; k < nPred; k++) {
    const a = k * N, b = (k - 1) * N;
    for (let i = 0; i < N; i++) errors[a + i] ^= errors[b + i];
  }
  const T = H.trajectory_time_s, S = T.length;
  const slider = document.getElementById("slider"), timeText = document.getElementById("time");
  slider.max = String(S - 1);
  const mapCanvas = document.getElementById("map"), ctx = mapCanvas.getContext("2d");
  const scale = Math.max(1, Math.floor(600 / Math.max(W, Hh)));
  mapCanvas.width = W * scale; mapCanvas.height = Hh * scale;
  const off = document.createElement("canvas"); off.width = W; off.height = Hh;
  const octx = off.getContext("2d"), img = octx.createImageData(W, Hh);
  const P = H.palettes;
  function paint(src, base, pal) {  // row 0 is the bottom row: flip while painting
    const d = img.data;
    for (let r = 0; r < Hh; r++) {
      const row = base + r * W, out = (Hh - 1 - r) * W * 4;
      for (let c = 0; c < W; c++) {
        const col = pal[src[row + c]], o = out + c * 4;
        d[o] = col[0]; d[o + 1] = col[1]; d[o + 2] = col[2]; d[o + 3] = 255;
      }
    }
    octx.putImageData(img, 0, 0);
  }
  const toPx = (x, y) => [(x - H.origin_m[0]) / H.resolution_m * scale,
                          mapCanvas.height - (y - H.origin_m[1]) / H.resolution_m * scale];
  const rgb = c => `rgb(${c[0]},${c[1]},${c[2]})`;
  const legends = {
    truth: [["free", P.state[1]], ["occupied", P.state[2]]],
    team: [["unknown", P.state[0]], ["free", P.state[1]], ["occupied", P.state[2]]],
    pred: [["correct free", P.error[1]], ["correct occupied", P.error[2]],
           ["wrongly free", P.error[3]], ["wrongly occupied", P.error[4]]],
    entropy: [["0 bit", P.entropy[0]], ["0.5 bit", P.entropy[P.entropy.length >> 1]],
              ["1 bit", P.entropy[P.entropy.length - 1]]],
  };
  function layer() { return document.querySelector('input[name="layer"]:checked').value; }
  function draw() {
    const k = Number(slider.value), t = T[k], L = layer();
    const m = Math.max(0, bisect(H.map_time_s, t)), s = bisect(H.snapshot_time_s, t);
    const p = bisect(H.prediction_time_s, t);
    let note = `map at ${H.map_time_s[m].toFixed(1)} s`;
    if (L === "truth") paint(truth, 0, P.state);
    else if (L === "team") paint(cells, m * N, P.state);
    else if (L === "entropy") paint(ent, m * N, P.entropy);
    else if (p >= 0) { paint(errors, p * N, P.error); note = `prediction of ${H.prediction_time_s[p].toFixed(1)} s` +
           (H.every_step_prediction ? "" : " (this log kept predictions at its snapshots only)"); }
    else { paint(new Uint8Array(N), 0, P.error); note = "no prediction yet (first one at " +
           (nPred ? H.prediction_time_s[0].toFixed(1) + " s)" : "none logged)"); }
    ctx.imageSmoothingEnabled = false;
    ctx.drawImage(off, 0, 0, mapCanvas.width, mapCanvas.height);
    if (document.getElementById("showtasks").checked && s >= 0) {
      ctx.strokeStyle = "rgb(220,0,180)"; ctx.lineWidth = 2;
      for (const [x, y] of H.tasks[s].xy) {
        const [px, py] = toPx(x, y);
        ctx.beginPath(); ctx.moveTo(px - 4, py - 4); ctx.lineTo(px + 4, py + 4);
        ctx.moveTo(px - 4, py + 4); ctx.lineTo(px + 4, py - 4); ctx.stroke();
      }
    }
    for (let i = 0; i < R; i++) {
      const col = rgb(P.robots[i % P.robots.length]);
      if (document.getElementById("showpaths").checked) {
        ctx.strokeStyle = col; ctx.lineWidth = 2; ctx.beginPath();
        for (let j = 0; j <= k; j++) {
          const [px, py] = toPx(traj[(j * R + i) * 2], traj[(j * R + i) * 2 + 1]);
          if (j === 0) ctx.moveTo(px, py); else ctx.lineTo(px, py);
        }
        ctx.stroke();
      }
      const [px, py] = toPx(traj[(k * R + i) * 2], traj[(k * R + i) * 2 + 1]);
      ctx.fillStyle = col; ctx.strokeStyle = "#000"; ctx.lineWidth = 1;
      ctx.beginPath(); ctx.arc(px, py, 5, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
    }
    timeText.textContent = `t = ${t.toFixed(1)} s`;
    document.getElementById("legend").innerHTML = legends[L].map(
      ([n, c]) => `<span style="background:${rgb(c)}"></span>${n}`).join("") +
      ' <b style="color:rgb(220,0,180);margin-left:8px">&times;</b> task (latest allocation)';
    document.getElementById("info").textContent = note;
    drawCurves(t);
  }
  const cv = document.getElementById("curves"), cc = cv.getContext("2d");
  const C = H.curves, tEnd = T[S - 1] || 1;
  const lines = [["explored", "explored (observable cells)", "#1f77b4"],
                 ["pred_acc_observable", "predicted-map accuracy", "#d62728"],
                 ["obs_acc_observable", "observed-map accuracy", "#2ca02c"]];
  function drawCurves(t) {
    const x0 = 40, y0 = 20, w = cv.width - 60, h = cv.height - 90;
    cc.clearRect(0, 0, cv.width, cv.height);
    cc.strokeStyle = "#888"; cc.lineWidth = 1; cc.strokeRect(x0, y0, w, h);
    cc.fillStyle = "#222"; cc.font = "11px sans-serif";
    for (const v of [0, 0.5, 1]) cc.fillText(v.toFixed(1), 8, y0 + h - v * h + 4);
    cc.fillText("0 s", x0, y0 + h + 14); cc.fillText(`${tEnd.toFixed(0)} s`, x0 + w - 24, y0 + h + 14);
    lines.forEach(([key, label, col], n) => {
      if (!C[key]) return;
      cc.strokeStyle = col; cc.lineWidth = 2; cc.beginPath();
      C[key].forEach((v, i) => { if (v === null) return; const px = x0 + C.time_s[i] / tEnd * w, py = y0 + h - v * h;
        if (i === 0) cc.moveTo(px, py); else cc.lineTo(px, py); });
      cc.stroke();
      const j = Math.max(0, bisect(C.time_s, t));
      cc.fillStyle = col;
      const v = C[key][j];
      cc.fillText(`${label}: ${v === null ? "n/a" : (100 * v).toFixed(1) + " %"}`, x0, y0 + h + 30 + 12 * n);
    });
    const cx = x0 + t / tEnd * w;
    cc.strokeStyle = "#000"; cc.setLineDash([4, 3]); cc.beginPath();
    cc.moveTo(cx, y0); cc.lineTo(cx, y0 + h); cc.stroke(); cc.setLineDash([]);
  }
  let timer = null;
  const playBtn = document.getElementById("play");
  playBtn.addEventListener("click", () => {
    if (timer) { clearInterval(timer); timer = null; playBtn.innerHTML = "&#9654; play"; return; }
    if (Number(slider.value) >= S - 1) slider.value = "0";
    playBtn.innerHTML = "&#10074;&#10074; pause";
    const stride = Math.max(1, Math.round(S / 300));
    timer = setInterval(() => {
      const k = Math.min(S - 1, Number(slider.value) + stride);
      slider.value = String(k); draw();
      if (k >= S - 1) { clearInterval(timer); timer = null; playBtn.innerHTML = "&#9654; play"; }
    }, 40);
  });
  slider.addEventListener("input", draw);
  for (const el of document.querySelectorAll("#layers input")) el.addEventListener("change", draw);
  draw();
  document.body.dataset.ready = "1";
})().catch(err => { console.error(err); document.body.dataset.ready = "error"; });
</script></body></html>
"""
