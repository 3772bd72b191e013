// The 3D view of an arm and its poses (three.js, static/vendor/three): the stick figure of
// each pose as computed by the wasm module, the measured TCPs, and each pose's deviation as a
// line magnified (thesis Figures 4-10, 4-24). Frame: the arm base frame, z up, millimetres.
import * as THREE from "three";
import { OrbitControls } from "../vendor/three/OrbitControls.js";

export function webglAvailable() {
  try {
    const c = document.createElement("canvas");
    return !!(c.getContext("webgl2") || c.getContext("webgl"));
  } catch (_) {
    return false;
  }
}

function lineSegments(points, color, opacity = 1) {
  const g = new THREE.BufferGeometry();
  g.setAttribute("position", new THREE.Float32BufferAttribute(points, 3));
  const m = new THREE.LineBasicMaterial({ color, transparent: opacity < 1, opacity });
  return new THREE.LineSegments(g, m);
}

// spec: {figures: [{points: [[x,y,z]...], segments: [[i,j]...], color, opacity}],
//        markers: [{points: [[x,y,z]], color, size}],
//        deviations: [{label, color, from: [[x,y,z]], vec: [[dx,dy,dz]]}], magnify}
export function armView(el, spec) {
  el.innerHTML = "";
  el.classList.add("view3d");
  if (!webglAvailable()) {
    el.innerHTML =
      '<p class="error">This browser offers no WebGL, which the 3D view needs. The tables and charts below show the same deviations.</p>';
    el.dataset.drawn = "0";
    return null;
  }
  const width = el.clientWidth || 600,
    height = el.clientHeight || 480;
  const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(window.devicePixelRatio);
  renderer.setSize(width, height);
  renderer.setClearColor(0xfbfcfd);
  el.appendChild(renderer.domElement);
  renderer.domElement.setAttribute("role", "img");
  renderer.domElement.setAttribute(
    "aria-label",
    spec.label || "3D view of the arm and its pose deviations",
  );
  renderer.domElement.tabIndex = 0;

  const scene = new THREE.Scene();
  const camera = new THREE.PerspectiveCamera(40, width / height, 1, 20000);
  camera.up.set(0, 0, 1);

  const all = [];
  let drawn = 0;
  // Ground grid in the x-y plane (100 mm squares) and the base frame's axes (200 mm).
  const grid = new THREE.GridHelper(2000, 20, 0xb0b8c2, 0xe0e4e8);
  grid.rotation.x = Math.PI / 2;
  scene.add(grid);
  const axes = new THREE.AxesHelper(200);
  scene.add(axes);

  for (const f of spec.figures || []) {
    const pts = [];
    for (const [i, j] of f.segments) pts.push(...f.points[i], ...f.points[j]);
    scene.add(lineSegments(pts, f.color || 0x334455, f.opacity ?? 1));
    all.push(...f.points);
    drawn++;
  }
  for (const m of spec.markers || []) {
    const g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.Float32BufferAttribute(m.points.flat(), 3));
    scene.add(
      new THREE.Points(
        g,
        new THREE.PointsMaterial({
          color: m.color || 0x222222,
          size: m.size || 8,
          sizeAttenuation: false,
        }),
      ),
    );
    all.push(...m.points);
    drawn += m.points.length;
  }
  const devGroups = [];
  for (const d of spec.deviations || []) {
    const pts = [];
    d.from.forEach((p, k) => {
      const v = d.vec[k];
      pts.push(
        ...p,
        p[0] + spec.magnify * v[0],
        p[1] + spec.magnify * v[1],
        p[2] + spec.magnify * v[2],
      );
    });
    const obj = lineSegments(pts, d.color, 1);
    obj.material.linewidth = 2;
    scene.add(obj);
    devGroups.push(obj);
    drawn += d.from.length;
  }

  // Frame the camera on everything drawn.
  const box = new THREE.Box3();
  all.forEach((p) => box.expandByPoint(new THREE.Vector3(...p)));
  box.expandByPoint(new THREE.Vector3(0, 0, 0));
  const center = box.getCenter(new THREE.Vector3());
  const size = box.getSize(new THREE.Vector3()).length() || 1000;
  camera.position.set(center.x + size * 0.9, center.y - size * 1.3, center.z + size * 0.7);
  const controls = new OrbitControls(camera, renderer.domElement);
  controls.target.copy(center);
  controls.update();

  const render = () => renderer.render(scene, camera);
  controls.addEventListener("change", render);
  // Keyboard: arrows rotate, +/- zoom (OrbitControls' own keys pan).
  renderer.domElement.addEventListener("keydown", (e) => {
    const step = 0.08;
    const offset = camera.position.clone().sub(controls.target);
    const sph = new THREE.Spherical().setFromVector3(
      new THREE.Vector3(offset.x, offset.z, -offset.y),
    );
    if (e.key === "ArrowLeft") sph.theta -= step;
    else if (e.key === "ArrowRight") sph.theta += step;
    else if (e.key === "ArrowUp") sph.phi = Math.max(0.05, sph.phi - step);
    else if (e.key === "ArrowDown") sph.phi = Math.min(Math.PI - 0.05, sph.phi + step);
    else if (e.key === "+" || e.key === "=") sph.radius *= 0.9;
    else if (e.key === "-") sph.radius *= 1.1;
    else return;
    e.preventDefault();
    const v = new THREE.Vector3().setFromSpherical(sph);
    camera.position.copy(controls.target).add(new THREE.Vector3(v.x, -v.z, v.y));
    camera.lookAt(controls.target);
    render();
  });
  const ro = new ResizeObserver(() => {
    if (!el.isConnected) {
      ro.disconnect();
      renderer.dispose();
      return;
    }
    const w = el.clientWidth,
      h = el.clientHeight;
    if (w > 0 && h > 0) {
      renderer.setSize(w, h);
      camera.aspect = w / h;
      camera.updateProjectionMatrix();
      render();
    }
  });
  ro.observe(el);
  render();
  el.dataset.drawn = String(drawn);
  return {
    setVisible(k, visible) {
      if (devGroups[k]) {
        devGroups[k].visible = visible;
        render();
      }
    },
    // Non-background pixels of the WebGL canvas, for the browser tests.
    ink() {
      const gl = renderer.getContext();
      const w = gl.drawingBufferWidth,
        h = gl.drawingBufferHeight;
      const px = new Uint8Array(w * h * 4);
      gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, px);
      let n = 0;
      for (let i = 0; i < px.length; i += 4)
        if (px[i] < 200 && (px[i] !== px[i + 1] || px[i] < 120)) n++;
      return n;
    },
  };
}
