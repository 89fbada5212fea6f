"""The dashboard's one page (``ubot.loop.dashboard``): plain HTML and a little script that
polls ``/state.json`` and reloads ``/frame.jpg`` as fast as the browser takes them."""

PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>ubot run</title>
<style>
 body { font: 14px system-ui, sans-serif; margin: 12px; background: #111; color: #ddd; }
 #wrap { display: flex; gap: 16px; align-items: flex-start; }
 #frame { max-width: 960px; width: 70vw; background: #000; border: 1px solid #333; }
 table { border-collapse: collapse; } td, th { padding: 2px 8px; text-align: right; border-bottom: 1px solid #333; }
 th { color: #999; font-weight: normal; text-align: left; }
 #stop { font-size: 20px; padding: 10px 28px; background: #c00; color: #fff; border: 0; border-radius: 6px; cursor: pointer; }
 #stop:disabled { background: #555; }
 .ended { color: #fa0; }
</style></head>
<body>
<h2>ubot run <span id="mode"></span> <span id="status"></span></h2>
<div id="wrap">
 <img id="frame" alt="live frame" src="">
 <div>
  <button id="stop">Stop</button>
  <table id="now">
   <tr><th>phase</th><td id="phase">–</td></tr>
   <tr><th>t (s)</th><td id="t">–</td></tr>
   <tr><th>α (rad)</th><td id="alpha">–</td></tr>
   <tr><th>f (Hz)</th><td id="f">–</td></tr>
   <tr><th>position (µm)</th><td id="pos">–</td></tr>
   <tr><th>frames</th><td id="frames">–</td></tr>
   <tr><th>latency p50 / p99 (ms)</th><td id="lat">–</td></tr>
  </table>
  <h3>Trials</h3>
  <table id="trials"><tr><th>run</th><th>final (µm)</th><th>|vx| (µm/s)</th><th>|vy| (µm/s)</th></tr></table>
 </div>
</div>
<script>
const token = new URLSearchParams(location.search).get("token");
const q = token ? "token=" + encodeURIComponent(token) : "";
const img = document.getElementById("frame");
let n = 0, running = true;
function nextFrame() { if (running) img.src = "/frame.jpg?" + q + "&n=" + (n++); }
img.onload = () => setTimeout(nextFrame, 50);
img.onerror = () => setTimeout(nextFrame, 300);
const fmt = (v, d) => (v === undefined || v === null) ? "–" : Number(v).toFixed(d);
async function poll() {
  try {
    const s = await (await fetch("/state.json?" + q, {cache: "no-store"})).json();
    document.getElementById("mode").textContent = s.mode;
    const st = document.getElementById("status");
    st.textContent = s.status === "running" ? (s.stop_requested ? "(stopping…)" : "") : "(" + s.status + ")";
    st.className = s.status === "running" ? "" : "ended";
    document.getElementById("phase").textContent = s.phase ?? "–";
    document.getElementById("t").textContent = fmt(s.t_s, 2);
    document.getElementById("alpha").textContent = fmt(s.alpha_rad, 3);
    document.getElementById("f").textContent = fmt(s.f_hz, 2);
    document.getElementById("pos").textContent = s.position_um ? s.position_um.map(v => v.toFixed(1)).join(", ") : "–";
    document.getElementById("frames").textContent = s.frames + (s.total_frames ? " / " + s.total_frames : "");
    document.getElementById("lat").textContent = s.latency_ms ? fmt(s.latency_ms.p50, 2) + " / " + fmt(s.latency_ms.p99, 2) : "–";
    const tb = document.getElementById("trials");
    while (tb.rows.length > 1) tb.deleteRow(1);
    for (const r of s.trials) {
      const row = tb.insertRow();
      for (const v of [r.method + " " + r.trial, fmt(r.final_position_error_um, 2), fmt(r.median_vx_error_um_s, 2),
                       fmt(r.median_vy_error_um_s, 2)]) row.insertCell().textContent = v;
    }
    if (s.status !== "running") { running = false; document.getElementById("stop").disabled = true; }
  } catch (e) { running = false; document.getElementById("status").textContent = "(run ended)"; }
  setTimeout(poll, 250);
}
document.getElementById("stop").onclick = async () => {
  document.getElementById("stop").disabled = true;
  await fetch("/stop?" + q, {method: "POST", headers: token ? {"X-Ubot-Token": token} : {}});
};
nextFrame(); poll();
</script>
</body></html>
"""
