// A real client loads our avatars: three.js's GLTFLoader in headless Chromium (WebGL on
// SwiftShader, no GPU), driven by playwright-core. For each GLB it checks what a user's
// engine would see — the morph targets of the head (names from extras.targetNames), the
// animations and their weight tracks, the named nodes — renders the scene once (with the
// animation advanced half way when there is one), saves a screenshot and fails when the
// screenshot is blank (the background only).
//
//   node .ci/viewer/check_glb.mjs OUTDIR FILE.glb[:targets[:animations]] ...
//
// `targets` (default 52) is the number of morph targets the node called `head` must have,
// `animations` (default 0) the least number of animations. Needs `three` and
// `playwright-core` under .ci/node_modules and Chromium at $CHROMIUM (default
// /usr/bin/chromium).
import http from "node:http";
import fs from "node:fs";
import path from "node:path";
import { fileURLToPath } from "node:url";
import { createRequire } from "node:module";

const here = path.dirname(fileURLToPath(import.meta.url));
const modules = path.join(here, "..", "node_modules");
const require = createRequire(path.join(modules, "noop.js"));
const { chromium } = require("playwright-core");

const [outDir, ...specs] = process.argv.slice(2);
if (!outDir || specs.length === 0) {
  console.error("usage: check_glb.mjs OUTDIR FILE.glb[:targets[:animations]] ...");
  process.exit(2);
}
fs.mkdirSync(outDir, { recursive: true });

const files = specs.map((s, i) => {
  const [file, targets = "52", animations = "0"] = s.split(":");
  return { file: path.resolve(file), url: `/glb/${i}.glb`, targets: +targets, animations: +animations };
});

const page = `<!doctype html><html><head><meta charset="utf-8">
<script type="importmap">{"imports":{"three":"/three/build/three.module.js","three/addons/":"/three/examples/jsm/"}}</script>
</head><body style="margin:0;background:#2e3035">
<script type="module">
import * as THREE from "three";
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";
window.check = async (url) => {
  const gltf = await new GLTFLoader().loadAsync(url);
  const scene = gltf.scene;
  const names = [];
  let head = null;
  scene.traverse((o) => {
    if (o.name) names.push(o.name);
    if (o.isMesh && (o.name === "head" || (o.parent && o.parent.name === "head")) && !head) head = o;
  });
  const targets = head && head.morphTargetDictionary ? Object.keys(head.morphTargetDictionary) : [];
  const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setSize(512, 512);
  renderer.setClearColor(0x2e3035);
  document.body.appendChild(renderer.domElement);
  const box = new THREE.Box3().setFromObject(head || scene);
  const size = box.getSize(new THREE.Vector3());
  const centre = box.getCenter(new THREE.Vector3());
  const camera = new THREE.PerspectiveCamera(30, 1, 0.01, 100);
  const dist = Math.max(size.x, size.y) / (2 * Math.tan((15 * Math.PI) / 180)) * 1.2;
  camera.position.set(centre.x, centre.y, centre.z + dist + size.z / 2);
  camera.lookAt(centre);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x444444, 2.0));
  const sun = new THREE.DirectionalLight(0xffffff, 2.0);
  sun.position.set(1, 1, 2);
  scene.add(sun);
  let tracks = 0;
  if (gltf.animations.length) {
    const mixer = new THREE.AnimationMixer(scene);
    for (const clip of gltf.animations) {
      tracks += clip.tracks.length;
      mixer.clipAction(clip).play();
    }
    mixer.update(gltf.animations[0].duration / 2);
  }
  renderer.render(scene, camera);
  // Non-background pixels.
  const gl = renderer.getContext();
  const px = new Uint8Array(512 * 512 * 4);
  gl.readPixels(0, 0, 512, 512, gl.RGBA, gl.UNSIGNED_BYTE, px);
  let lit = 0;
  for (let i = 0; i < px.length; i += 4) {
    if (Math.abs(px[i] - 0x2e) + Math.abs(px[i + 1] - 0x30) + Math.abs(px[i + 2] - 0x35) > 30) lit++;
  }
  return {
    nodes: names,
    headTargets: targets.length,
    targetNames: targets.slice(0, 5),
    animations: gltf.animations.map((a) => ({ name: a.name, duration: a.duration, tracks: a.tracks.length })),
    tracks,
    litFraction: lit / (512 * 512),
  };
};
window.ready = true;
</script></body></html>`;

const threeDir = path.join(modules, "three");
const server = http.createServer((req, res) => {
  const u = decodeURIComponent(req.url.split("?")[0]);
  let file = null;
  if (u === "/" || u === "/index.html") {
    res.writeHead(200, { "content-type": "text/html" });
    return res.end(page);
  }
  if (u.startsWith("/three/")) file = path.join(threeDir, path.normalize(u.slice(7)));
  const g = files.find((f) => f.url === u);
  if (g) file = g.file;
  if (!file || !fs.existsSync(file)) {
    res.writeHead(404);
    return res.end();
  }
  const type = file.endsWith(".js") ? "text/javascript" : "application/octet-stream";
  res.writeHead(200, { "content-type": type });
  fs.createReadStream(file).pipe(res);
});
await new Promise((r) => server.listen(0, "127.0.0.1", r));
const port = server.address().port;

const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
  args: [
    "--headless=new", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
    "--disable-quic", "--no-first-run", "--disable-background-networking", "--disable-component-update",
    "--disable-sync",
  ],
});
let failed = false;
try {
  const tab = await browser.newPage({ viewport: { width: 512, height: 512 } });
  tab.on("pageerror", (e) => console.error("page error:", e.message));
  for (const [i, f] of files.entries()) {
    await tab.goto(`http://127.0.0.1:${port}/`);
    await tab.waitForFunction(() => window.ready === true);
    const r = await tab.evaluate((url) => window.check(url), f.url);
    const shot = path.join(outDir, `${path.basename(f.file, ".glb")}_${i}.png`);
    await tab.locator("canvas").screenshot({ path: shot });
    const problems = [];
    if (r.headTargets !== f.targets) problems.push(`head has ${r.headTargets} morph targets, expected ${f.targets}`);
    if (r.animations.length < f.animations) problems.push(`${r.animations.length} animations, expected ≥ ${f.animations}`);
    if (f.animations > 0 && r.tracks === 0) problems.push("the animation has no tracks");
    if (r.litFraction < 0.02) problems.push(`screenshot is blank (${(100 * r.litFraction).toFixed(2)} % non-background)`);
    console.log(JSON.stringify({ file: f.file, screenshot: shot, ...r, problems }));
    if (problems.length) failed = true;
  }
} finally {
  await browser.close();
  server.close();
}
process.exit(failed ? 1 : 0);
