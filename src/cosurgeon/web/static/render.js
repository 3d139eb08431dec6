// The scene in plain WebGL 1 (no third-party code): the MuJoCo model's primitive geoms, drawn from the endoscope
// camera, with the bodies' poses of each frame. The server exports the geometry (cosurgeon.web.scene); nothing is
// simulated here. Without WebGL the view falls back to a top-down Canvas 2D sketch of the same geoms.

function quatMat(q) {
  // (w, x, y, z) -> row-major 3x3
  const [w, x, y, z] = q;
  return [
    1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
    2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
    2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
  ];
}

function mul3(a, b) {
  const o = new Array(9);
  for (let i = 0; i < 3; i++) for (let j = 0; j < 3; j++) {
    o[3 * i + j] = a[3 * i] * b[j] + a[3 * i + 1] * b[3 + j] + a[3 * i + 2] * b[6 + j];
  }
  return o;
}

function apply3(m, v) {
  return [m[0] * v[0] + m[1] * v[1] + m[2] * v[2], m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
    m[6] * v[0] + m[7] * v[1] + m[8] * v[2]];
}

// Column-major 4x4 from a row-major rotation R, a translation t and per-axis scale s.
function model4(R, t, s) {
  return new Float32Array([
    R[0] * s[0], R[3] * s[0], R[6] * s[0], 0,
    R[1] * s[1], R[4] * s[1], R[7] * s[1], 0,
    R[2] * s[2], R[5] * s[2], R[8] * s[2], 0,
    t[0], t[1], t[2], 1,
  ]);
}

function mul4(a, b) {
  const o = new Float32Array(16);
  for (let c = 0; c < 4; c++) for (let r = 0; r < 4; r++) {
    let v = 0;
    for (let k = 0; k < 4; k++) v += a[k * 4 + r] * b[c * 4 + k];
    o[c * 4 + r] = v;
  }
  return o;
}

function perspective(fovyDeg, aspect, near, far) {
  const f = 1 / Math.tan((fovyDeg * Math.PI) / 360);
  return new Float32Array([f / aspect, 0, 0, 0, 0, f, 0, 0, 0, 0, (far + near) / (near - far), -1,
    0, 0, (2 * far * near) / (near - far), 0]);
}

function viewMatrix(pos, xmat) {
  // The camera frame's rotation R (row-major, columns are its axes in the world): view = [R^T | -R^T p].
  const Rt = [xmat[0], xmat[3], xmat[6], xmat[1], xmat[4], xmat[7], xmat[2], xmat[5], xmat[8]];
  const t = apply3(Rt, pos).map((v) => -v);
  return model4(Rt, t, [1, 1, 1]);
}

// ---------------------------------------------------------------------------------------------- unit meshes
function boxMesh() {
  const p = [], n = [];
  const faces = [[0, 1], [0, -1], [1, 1], [1, -1], [2, 1], [2, -1]];
  for (const [axis, sign] of faces) {
    const u = (axis + 1) % 3, v = (axis + 2) % 3;
    const corners = [[-1, -1], [1, -1], [1, 1], [-1, -1], [1, 1], [-1, 1]];
    for (const [a, b] of corners) {
      const q = [0, 0, 0];
      q[axis] = sign; q[u] = sign > 0 ? a : b; q[v] = sign > 0 ? b : a;
      const nn = [0, 0, 0]; nn[axis] = sign;
      p.push(...q); n.push(...nn);
    }
  }
  return { p, n };
}

function sphereMesh(seg = 16, rings = 10) {
  const p = [], n = [];
  const pt = (i, j) => {
    const th = (Math.PI * i) / rings, ph = (2 * Math.PI * j) / seg;
    return [Math.sin(th) * Math.cos(ph), Math.sin(th) * Math.sin(ph), Math.cos(th)];
  };
  for (let i = 0; i < rings; i++) for (let j = 0; j < seg; j++) {
    const a = pt(i, j), b = pt(i + 1, j), c = pt(i + 1, j + 1), d = pt(i, j + 1);
    for (const q of [a, b, c, a, c, d]) { p.push(...q); n.push(...q); }
  }
  return { p, n };
}

function cylinderMesh(seg = 24) {
  const p = [], n = [];
  for (let j = 0; j < seg; j++) {
    const a0 = (2 * Math.PI * j) / seg, a1 = (2 * Math.PI * (j + 1)) / seg;
    const c0 = Math.cos(a0), s0 = Math.sin(a0), c1 = Math.cos(a1), s1 = Math.sin(a1);
    const side = [[c0, s0, -1], [c1, s1, -1], [c1, s1, 1], [c0, s0, -1], [c1, s1, 1], [c0, s0, 1]];
    for (const q of side) { p.push(...q); n.push(q[0], q[1], 0); }
    for (const z of [1, -1]) {
      const cap = z > 0 ? [[0, 0, z], [c0, s0, z], [c1, s1, z]] : [[0, 0, z], [c1, s1, z], [c0, s0, z]];
      for (const q of cap) { p.push(...q); n.push(0, 0, z); }
    }
  }
  return { p, n };
}

function planeMesh() {
  const p = [-1, -1, 0, 1, -1, 0, 1, 1, 0, -1, -1, 0, 1, 1, 0, -1, 1, 0];
  return { p, n: [0, 0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1] };
}

const VS = `attribute vec3 p; attribute vec3 n; uniform mat4 mvp; uniform mat4 m; varying vec3 vn;
void main() { gl_Position = mvp * vec4(p, 1.0); vn = (m * vec4(n, 0.0)).xyz; }`;
const FS = `precision mediump float; uniform vec4 color; varying vec3 vn;
void main() { vec3 L = normalize(vec3(0.3, -0.6, 1.0)); float d = abs(dot(normalize(vn), L));
  gl_FragColor = vec4(color.rgb * (0.35 + 0.65 * d), color.a); }`;

export class SceneView {
  constructor(canvas) {
    this.canvas = canvas;
    this.scene = null;
    this.bodies = null;
    this.mode = 'none';
    const gl = canvas.getContext('webgl', { antialias: true });
    if (gl) {
      this.gl = gl;
      this.mode = 'webgl';
      this._initGL();
    } else {
      this.ctx = canvas.getContext('2d');
      this.mode = this.ctx ? 'canvas2d' : 'none';
    }
  }

  _initGL() {
    const gl = this.gl;
    const sh = (type, src) => {
      const s = gl.createShader(type);
      gl.shaderSource(s, src);
      gl.compileShader(s);
      return s;
    };
    const prog = gl.createProgram();
    gl.attachShader(prog, sh(gl.VERTEX_SHADER, VS));
    gl.attachShader(prog, sh(gl.FRAGMENT_SHADER, FS));
    gl.linkProgram(prog);
    this.prog = prog;
    this.loc = {
      p: gl.getAttribLocation(prog, 'p'), n: gl.getAttribLocation(prog, 'n'),
      mvp: gl.getUniformLocation(prog, 'mvp'), m: gl.getUniformLocation(prog, 'm'),
      color: gl.getUniformLocation(prog, 'color'),
    };
    this.meshes = {};
    for (const [name, mesh] of Object.entries({
      box: boxMesh(), sphere: sphereMesh(), cylinder: cylinderMesh(), plane: planeMesh(),
    })) {
      const pb = gl.createBuffer();
      gl.bindBuffer(gl.ARRAY_BUFFER, pb);
      gl.bufferData(gl.ARRAY_BUFFER, new Float32Array(mesh.p), gl.STATIC_DRAW);
      const nb = gl.createBuffer();
      gl.bindBuffer(gl.ARRAY_BUFFER, nb);
      gl.bufferData(gl.ARRAY_BUFFER, new Float32Array(mesh.n), gl.STATIC_DRAW);
      this.meshes[name] = { pb, nb, count: mesh.p.length / 3 };
    }
    gl.enable(gl.DEPTH_TEST);
    gl.enable(gl.BLEND);
    gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
  }

  setScene(scene) {
    this.scene = scene;
  }

  // Draw calls of the scene for the bodies' poses: [meshName, R (row-major 3x3), t, scale, rgba].
  _parts(bodies) {
    const out = [];
    for (const g of this.scene.geoms) {
      const b = bodies[g.body];
      const Rb = quatMat(b.slice(3, 7));
      const R = mul3(Rb, quatMat(g.quat));
      const off = apply3(Rb, g.pos);
      const t = [b[0] + off[0], b[1] + off[1], b[2] + off[2]];
      const s = g.size;
      if (g.type === 'box') out.push(['box', R, t, s, g.rgba]);
      else if (g.type === 'sphere') out.push(['sphere', R, t, [s[0], s[0], s[0]], g.rgba]);
      else if (g.type === 'ellipsoid') out.push(['sphere', R, t, s, g.rgba]);
      else if (g.type === 'cylinder') out.push(['cylinder', R, t, [s[0], s[0], s[1]], g.rgba]);
      else if (g.type === 'plane') out.push(['plane', R, t, [s[0] || 1, s[1] || 1, 1], g.rgba]);
      else if (g.type === 'capsule') {
        out.push(['cylinder', R, t, [s[0], s[0], s[1]], g.rgba]);
        for (const z of [s[1], -s[1]]) {
          const e = apply3(R, [0, 0, z]);
          out.push(['sphere', R, [t[0] + e[0], t[1] + e[1], t[2] + e[2]], [s[0], s[0], s[0]], g.rgba]);
        }
      }
    }
    return out;
  }

  draw(bodies) {
    this.bodies = bodies;
    if (!this.scene || !bodies) return;
    if (this.mode === 'webgl') this._drawGL(bodies);
    else if (this.mode === 'canvas2d') this._draw2D(bodies);
  }

  _drawGL(bodies) {
    const gl = this.gl, c = this.canvas, cam = this.scene.camera;
    gl.viewport(0, 0, c.width, c.height);
    gl.clearColor(0.08, 0.09, 0.11, 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    gl.useProgram(this.prog);
    const vp = mul4(perspective(cam.fovy, c.width / c.height, 0.005, 5), viewMatrix(cam.pos, cam.xmat));
    const parts = this._parts(bodies);
    parts.sort((a, b) => b[4][3] - a[4][3]); // opaque first
    for (const [name, R, t, s, rgba] of parts) {
      const mesh = this.meshes[name];
      const m = model4(R, t, s);
      const inv = model4(R, [0, 0, 0], s.map((v) => (v ? 1 / v : 0)));
      gl.uniformMatrix4fv(this.loc.mvp, false, mul4(vp, m));
      gl.uniformMatrix4fv(this.loc.m, false, inv);
      gl.uniform4fv(this.loc.color, rgba);
      gl.bindBuffer(gl.ARRAY_BUFFER, mesh.pb);
      gl.enableVertexAttribArray(this.loc.p);
      gl.vertexAttribPointer(this.loc.p, 3, gl.FLOAT, false, 0, 0);
      gl.bindBuffer(gl.ARRAY_BUFFER, mesh.nb);
      gl.enableVertexAttribArray(this.loc.n);
      gl.vertexAttribPointer(this.loc.n, 3, gl.FLOAT, false, 0, 0);
      gl.drawArrays(gl.TRIANGLES, 0, mesh.count);
    }
  }

  _draw2D(bodies) {
    // Top-down: x right, y up on the screen, 1 px per 0.5 mm around the scene's centre.
    const ctx = this.ctx, c = this.canvas;
    ctx.fillStyle = '#15171c';
    ctx.fillRect(0, 0, c.width, c.height);
    const scale = Math.min(c.width, c.height) / 0.25;
    const parts = this._parts(bodies).filter((p) => p[0] !== 'plane');
    parts.sort((a, b) => a[2][2] - b[2][2]);
    for (const [name, , t, s, rgba] of parts) {
      const x = c.width / 2 + t[0] * scale, y = c.height / 2 - t[1] * scale;
      ctx.fillStyle = `rgba(${rgba[0] * 255},${rgba[1] * 255},${rgba[2] * 255},${rgba[3]})`;
      if (name === 'box') ctx.fillRect(x - s[0] * scale, y - s[1] * scale, 2 * s[0] * scale, 2 * s[1] * scale);
      else {
        ctx.beginPath();
        ctx.arc(x, y, Math.max(1, s[0] * scale), 0, 2 * Math.PI);
        ctx.fill();
      }
    }
  }
}
