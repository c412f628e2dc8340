// The 3D view: a WebGL2 drawing of the mesh the server sends (GET mesh), with the
// field's normals at its vertices and the server renderer's shading, seen through
// the same orbit camera as idrag_render::Camera. Orbit and zoom only redraw; picking
// casts the camera ray at the mesh here, and the server moves the hit onto the exact
// surface.

const VERTEX = `#version 300 es
uniform vec3 eye, right, up, forward;
uniform float tanHalf;
in vec3 position;
in vec3 normal;
out vec3 vNormal;
out vec3 vPosition;
void main() {
  vec3 d = position - eye;
  float z = dot(d, forward);
  const float near = 0.05, far = 50.0;
  gl_Position = vec4(dot(d, right) / tanHalf, dot(d, up) / tanHalf,
                     (z * (far + near) - 2.0 * far * near) / (far - near), z);
  vNormal = normal;
  vPosition = position;
}`;

// idrag_render's shade(): ambient, diffuse from a fixed light, a rim, a highlight.
const FRAGMENT = `#version 300 es
precision highp float;
uniform vec3 eye;
uniform vec3 colour;
in vec3 vNormal;
in vec3 vPosition;
out vec4 outColour;
void main() {
  vec3 n = normalize(vNormal);
  vec3 dir = normalize(vPosition - eye);
  vec3 light = normalize(vec3(0.4, 0.8, 0.5));
  float diffuse = max(dot(n, light), 0.0);
  float rim = pow(1.0 - abs(dot(n, -dir)), 2.0) * 0.2;
  float spec = pow(max(dot(n, normalize(light - dir)), 0.0), 40.0) * 0.35;
  float shade = 0.22 + 0.7 * diffuse + rim;
  outColour = vec4(min(colour * shade + vec3(spec), vec3(1.0)), 1.0);
}`;

const BACKGROUND = [250 / 255, 250 / 255, 250 / 255];
const COLOUR = [200 / 255, 170 / 255, 120 / 255];

export const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
export const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const norm = (a) => { const l = Math.hypot(...a) || 1e-12; return a.map((v) => v / l); };
const rad = (d) => (d * Math.PI) / 180;

/// The orbit camera of idrag_render::Camera (target at the origin).
/// A unit normal's component c is sent as round(c · NORMAL) (surface.rs).
const NORMAL = 4095;

/// A frame's packed numbers (crates/studio/src/surface.rs): each the difference to
/// the one before it in its channel, as zigzag LEB128 varints.
class Numbers {
  constructor(bytes) { this.bytes = bytes; this.at = 0; }

  /// Fills `out` with the next `out.length` numbers, `stride` channels interleaved.
  deltas(out, stride) {
    const b = this.bytes, last = new Float64Array(stride);
    let at = this.at;
    for (let k = 0, c = 0; k < out.length; k++) {
      let z = 0, place = 1, byte;
      do {
        if (at >= b.length) throw new Error("a truncated frame");
        byte = b[at++];
        z += (byte & 127) * place;
        place *= 128;
      } while (byte & 128);
      last[c] += z % 2 ? -(z + 1) / 2 : z / 2;
      out[k] = last[c];
      c = c + 1 === stride ? 0 : c + 1;
    }
    this.at = at;
    return out;
  }

  end() {
    if (this.at !== this.bytes.length) throw new Error(`${this.bytes.length - this.at} bytes after a frame's numbers`);
  }
}

/// A frame's first four bytes as text (its kind).
const magicOf = (buffer) => String.fromCharCode(...new Uint8Array(buffer, 0, Math.min(4, buffer.byteLength)));

/// A mesh frame from the server as `setMesh` takes it: its magic, its header and
/// its numbers, inflated (raw deflate, as the server packs them).
export async function unpackMesh(buffer) {
  const magic = magicOf(buffer);
  if (magic !== "IDRM" || buffer.byteLength < 36) throw new Error("not a mesh from the studio");
  const packed = new Blob([new Uint8Array(buffer, 36)]).stream().pipeThrough(new DecompressionStream("deflate-raw"));
  const bytes = new Uint8Array(await new Response(packed).arrayBuffer());
  return { magic, head: new DataView(buffer, 0, 36), numbers: new Numbers(bytes) };
}

/// An offsets frame as `setOffsets` takes it (its numbers are not deflated).
export function unpackOffsets(buffer) {
  const magic = magicOf(buffer);
  if (magic !== "IDRO" || buffer.byteLength < 12) throw new Error("not offsets from the studio");
  return { magic, head: new DataView(buffer, 0, 12), numbers: new Numbers(new Uint8Array(buffer, 12)) };
}

export function cameraFrame(cam) {
  const a = rad(cam.orbit), e = rad(cam.elevation);
  const eye = [cam.distance * Math.cos(e) * Math.sin(a), cam.distance * Math.sin(e), cam.distance * Math.cos(e) * Math.cos(a)];
  const forward = norm(sub([0, 0, 0], eye));
  const right = norm(cross(forward, [0, 1, 0]));
  return { eye, right, up: cross(right, forward), forward, tanHalf: Math.tan(rad(cam.fov) / 2) };
}

function compile(gl, type, source) {
  const s = gl.createShader(type);
  gl.shaderSource(s, source);
  gl.compileShader(s);
  if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(`shader: ${gl.getShaderInfoLog(s)}`);
  return s;
}

export class MeshView {
  constructor(canvas) {
    // Antialiased by a multisampled framebuffer of our own (draw), so that live
    // frames can skip it.
    const gl = canvas.getContext("webgl2", { antialias: false, preserveDrawingBuffer: true });
    if (!gl) throw new Error("this browser has no WebGL2");
    this.gl = gl;
    this.canvas = canvas;
    const prog = gl.createProgram();
    gl.attachShader(prog, compile(gl, gl.VERTEX_SHADER, VERTEX));
    gl.attachShader(prog, compile(gl, gl.FRAGMENT_SHADER, FRAGMENT));
    gl.linkProgram(prog);
    if (!gl.getProgramParameter(prog, gl.LINK_STATUS)) throw new Error(`program: ${gl.getProgramInfoLog(prog)}`);
    this.prog = prog;
    this.vao = gl.createVertexArray();
    this.buffers = { position: gl.createBuffer(), normal: gl.createBuffer(), index: gl.createBuffer() };
    this.count = 0;
    this.positions = null;
    this.indices = null;
    this.version = 0;
    this.smooth = true;
  }

  /// Takes the server's binary mesh, unpacked ([`unpackMesh`]; the layout in
  /// crates/studio/src/surface.rs): `IDRM`, n, m, lo[3], step[3], then 3n
  /// positions (lo + q · step), 3n normals (q / 4095) and 3m indices.
  setMesh(frame) {
    if (frame.magic !== "IDRM") throw new Error("not a mesh from the studio");
    const { head, numbers } = frame;
    const n = head.getUint32(4, true), m = head.getUint32(8, true);
    const lo = [0, 1, 2].map((e) => head.getFloat32(12 + 4 * e, true));
    const step = [0, 1, 2].map((e) => head.getFloat32(24 + 4 * e, true));
    const q = numbers.deltas(new Float64Array(3 * n), 3);
    const normals = numbers.deltas(new Float32Array(3 * n), 3);
    const indices = numbers.deltas(new Uint32Array(3 * m), 1);
    numbers.end();
    if (indices.some((i) => i >= n)) throw new Error(`a face of a vertex beyond the ${n} sent`);
    this.positions = new Float32Array(3 * n);
    for (let k = 0; k < 3 * n; k++) {
      this.positions[k] = lo[k % 3] + q[k] * step[k % 3];
      normals[k] /= NORMAL;
    }
    this.indices = indices;
    // What the offsets frames after this mesh move its vertices along.
    this.base = { positions: this.positions, normals };
    const gl = this.gl;
    gl.bindVertexArray(this.vao);
    for (const [name, data] of [["position", this.positions], ["normal", normals]]) {
      const loc = gl.getAttribLocation(this.prog, name);
      gl.bindBuffer(gl.ARRAY_BUFFER, this.buffers[name]);
      gl.bufferData(gl.ARRAY_BUFFER, data, gl.STATIC_DRAW);
      gl.enableVertexAttribArray(loc);
      gl.vertexAttribPointer(loc, 3, gl.FLOAT, false, 0, 0);
    }
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, this.buffers.index);
    gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, this.indices, gl.STATIC_DRAW);
    gl.bindVertexArray(null);
    this.count = 3 * m;
    this.version += 1;
    return { vertices: n, triangles: m };
  }

  /// Takes an offsets frame for the vertices of the mesh shown (a live drag's frame
  /// that keeps the topology, [`unpackOffsets`]): `b"IDRO"`, `u32` n, `f32` scale, then n
  /// numbers q; vertex v moves to b_v + q_v · scale · n_v along the normal the mesh
  /// gave it. Normals and faces stay.
  setOffsets(frame) {
    if (frame.magic !== "IDRO") throw new Error("not offsets from the studio");
    const { head, numbers } = frame;
    const n = head.getUint32(4, true), scale = head.getFloat32(8, true);
    if (!this.base || n * 3 !== this.base.positions.length) throw new Error(`offsets for ${n} vertices, the mesh has ${this.base ? this.base.positions.length / 3 : 0}`);
    const q = numbers.deltas(new Float64Array(n), 1);
    numbers.end();
    const { positions: b, normals: nv } = this.base;
    const p = new Float32Array(3 * n);
    for (let v = 0; v < n; v++) {
      const s = q[v] * scale;
      p[3 * v] = b[3 * v] + s * nv[3 * v];
      p[3 * v + 1] = b[3 * v + 1] + s * nv[3 * v + 1];
      p[3 * v + 2] = b[3 * v + 2] + s * nv[3 * v + 2];
    }
    this.positions = p;
    const gl = this.gl;
    gl.bindBuffer(gl.ARRAY_BUFFER, this.buffers.position);
    gl.bufferSubData(gl.ARRAY_BUFFER, 0, this.positions);
    this.version += 1;
    return { vertices: n, triangles: this.count / 3 };
  }

  draw(cam) {
    // The page redraws its overlay on every mouse move: the mesh only when it or the
    // camera changed (on a CPU rasteriser a draw of a 30k-triangle mesh is costly).
    const { width: w, height: h } = this.canvas;
    const key = `${this.version} ${cam.orbit} ${cam.elevation} ${cam.distance} ${cam.fov} ${w} ${this.smooth}`;
    if (key === this.drawnKey) return;
    this.drawnKey = key;
    const gl = this.gl;
    // Multisampled when still; while a live drag streams surfaces, straight to the
    // canvas (four samples a pixel cost a CPU rasteriser a third of the frame rate).
    const target = this.smooth ? this.multisampled(w, h) : null;
    gl.bindFramebuffer(gl.FRAMEBUFFER, target);
    gl.viewport(0, 0, w, h);
    gl.clearColor(...BACKGROUND, 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    if (this.count) {
      const f = cameraFrame(cam);
      gl.useProgram(this.prog);
      for (const k of ["eye", "right", "up", "forward"]) gl.uniform3fv(gl.getUniformLocation(this.prog, k), f[k]);
      gl.uniform1f(gl.getUniformLocation(this.prog, "tanHalf"), f.tanHalf);
      gl.uniform3fv(gl.getUniformLocation(this.prog, "colour"), COLOUR);
      gl.enable(gl.DEPTH_TEST);
      gl.bindVertexArray(this.vao);
      gl.drawElements(gl.TRIANGLES, this.count, gl.UNSIGNED_INT, 0);
      gl.bindVertexArray(null);
    }
    if (target) {
      gl.bindFramebuffer(gl.READ_FRAMEBUFFER, target);
      gl.bindFramebuffer(gl.DRAW_FRAMEBUFFER, null);
      gl.blitFramebuffer(0, 0, w, h, 0, 0, w, h, gl.COLOR_BUFFER_BIT, gl.NEAREST);
      gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    }
  }

  /// A framebuffer of up to four samples a pixel at w × h (made once per size).
  multisampled(w, h) {
    const gl = this.gl;
    if (this.msaa && this.msaa.w === w && this.msaa.h === h) return this.msaa.fb;
    const samples = Math.min(4, gl.getParameter(gl.MAX_SAMPLES));
    const fb = gl.createFramebuffer();
    gl.bindFramebuffer(gl.FRAMEBUFFER, fb);
    for (const [format, attachment] of [[gl.RGBA8, gl.COLOR_ATTACHMENT0], [gl.DEPTH_COMPONENT24, gl.DEPTH_ATTACHMENT]]) {
      const rb = gl.createRenderbuffer();
      gl.bindRenderbuffer(gl.RENDERBUFFER, rb);
      gl.renderbufferStorageMultisample(gl.RENDERBUFFER, samples, format, w, h);
      gl.framebufferRenderbuffer(gl.FRAMEBUFFER, attachment, gl.RENDERBUFFER, rb);
    }
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    this.msaa = { w, h, fb };
    return fb;
  }

  /// The nearest point where the camera ray through pixel (px, py) of a size × size
  /// view meets the mesh, and that triangle's normal; null if it misses.
  intersect(cam, px, py, size) {
    if (!this.indices) return null;
    const f = cameraFrame(cam);
    const sx = (2 * px / size - 1) * f.tanHalf, sy = (1 - 2 * py / size) * f.tanHalf;
    const d = norm([0, 1, 2].map((k) => f.forward[k] + sx * f.right[k] + sy * f.up[k]));
    const P = this.positions, I = this.indices;
    let best = Infinity, normal = null;
    // Möller–Trumbore over every triangle.
    for (let t = 0; t < I.length; t += 3) {
      const a = 3 * I[t], b = 3 * I[t + 1], c = 3 * I[t + 2];
      const e1 = [P[b] - P[a], P[b + 1] - P[a + 1], P[b + 2] - P[a + 2]];
      const e2 = [P[c] - P[a], P[c + 1] - P[a + 1], P[c + 2] - P[a + 2]];
      const p = cross(d, e2);
      const det = dot(e1, p);
      if (Math.abs(det) < 1e-12) continue;
      const s = [f.eye[0] - P[a], f.eye[1] - P[a + 1], f.eye[2] - P[a + 2]];
      const u = dot(s, p) / det;
      if (u < 0 || u > 1) continue;
      const q = cross(s, e1);
      const v = dot(d, q) / det;
      if (v < 0 || u + v > 1) continue;
      const dist = dot(e2, q) / det;
      if (dist > 1e-6 && dist < best) { best = dist; normal = norm(cross(e1, e2)); }
    }
    if (!normal) return null;
    return { point: [0, 1, 2].map((k) => f.eye[k] + best * d[k]), normal };
  }
}
