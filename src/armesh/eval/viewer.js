// ARMesh level-of-detail viewer: the page script that armesh/viewer.py inlines.
//
// The page holds a timeline (see viewer.py): simplex occurrences sorted by birth level
// with their death level, and vertex position changes sorted by level. Showing k
// vertices (level L = k - 1) keeps the occurrences with birth <= L < death and the last
// position of every vertex, so a slider move costs O(what exists up to L).
//
// Drawing: WebGL 1 (flat two-sided shading with a light fixed to the camera, wires as
// screen-space quads, points as round sprites), or, when no WebGL context can be made,
// a Canvas 2D painter's-algorithm renderer that draws the same scene.
(function () {
  "use strict";

  var SURFACE = [0.68, 0.74, 0.84];
  var EDGE = [0.85, 0.38, 0.12];
  var POINT = [0.16, 0.36, 0.80];
  var WIRE_LINE = [0.22, 0.25, 0.32];
  var AMBIENT = 0.30, KEY = 0.65, FILL = 0.15;
  var KEY_DIR = normalize3([-0.60, 0.65, 0.45]);
  var FILL_DIR = normalize3([0.80, -0.15, 0.58]);
  var FOV_Y = 30 * Math.PI / 180;
  var WIRE_PX = 3.0;   // wire width in CSS pixels
  var POINT_PX = 9.0;  // point diameter in CSS pixels

  // ------------------------------------------------------------------ data
  var TYPES = {"<u2": Uint16Array, "<i4": Int32Array, "<f4": Float32Array};

  function decode(packed) {  // [dtype, base64]; little-endian, as every WebGL host
    var bin = atob(packed[1]), bytes = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    return new TYPES[packed[0]](bytes.buffer);
  }

  var data = JSON.parse(document.getElementById("armesh-data").textContent);
  var A = {};
  Object.keys(data.arrays).forEach(function (name) {
    A[name] = decode(data.arrays[name]);
  });
  var N = data.nVertices;

  function upperBound(sorted, x) {  // first index whose value is > x
    var lo = 0, hi = sorted.length;
    while (lo < hi) {
      var mid = (lo + hi) >> 1;
      if (sorted[mid] <= x) lo = mid + 1; else hi = mid;
    }
    return lo;
  }

  // Alive occurrences at level L, as a flat Int32Array of `width` vertex ids each.
  function alive(simplices, birth, death, width, L) {
    var end = upperBound(birth, L), out = new Int32Array(end * width), m = 0;
    for (var i = 0; i < end; i++) {
      if (death[i] > L) {
        for (var j = 0; j < width; j++) out[m++] = simplices[i * width + j];
      }
    }
    return out.subarray(0, m);
  }

  function sceneAt(k) {
    var L = k - 1, pos = new Float32Array(3 * k), P = A.positions;
    var end = upperBound(A.position_level, L);
    for (var i = 0; i < end; i++) {  // sorted by level: the latest position wins
      var v = A.position_vertex[i];
      pos[3 * v] = P[3 * i]; pos[3 * v + 1] = P[3 * i + 1]; pos[3 * v + 2] = P[3 * i + 2];
    }
    return {
      k: k, positions: pos,
      triangles: alive(A.triangles, A.triangle_birth, A.triangle_death, 3, L),
      wires: alive(A.wires, A.wire_birth, A.wire_death, 2, L),
      points: alive(A.points, A.point_birth, A.point_death, 1, L),
      nEdges: A.n_edges[L]
    };
  }

  // ------------------------------------------------------------ vector math
  function normalize3(v) {
    var l = Math.hypot(v[0], v[1], v[2]) || 1;
    return [v[0] / l, v[1] / l, v[2] / l];
  }

  function cross3(a, b) {
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  }

  // Column-major 4x4 matrices, as WebGL wants them.
  function lookAt(eye, target, up) {
    var z = normalize3([eye[0] - target[0], eye[1] - target[1], eye[2] - target[2]]);
    var x = normalize3(cross3(up, z)), y = cross3(z, x);
    function dot(a) { return a[0] * eye[0] + a[1] * eye[1] + a[2] * eye[2]; }
    return new Float32Array([x[0], y[0], z[0], 0, x[1], y[1], z[1], 0,
                             x[2], y[2], z[2], 0, -dot(x), -dot(y), -dot(z), 1]);
  }

  function perspective(fovY, aspect, near, far) {
    var f = 1 / Math.tan(fovY / 2), nf = 1 / (near - far);
    return new Float32Array([f / aspect, 0, 0, 0, 0, f, 0, 0,
                             0, 0, (far + near) * nf, -1, 0, 0, 2 * far * near * nf, 0]);
  }

  function transform(m, x, y, z, out, o) {  // out[o..o+3] = m * (x, y, z, 1)
    for (var r = 0; r < 4; r++) {
      out[o + r] = m[r] * x + m[4 + r] * y + m[8 + r] * z + m[12 + r];
    }
  }

  // --------------------------------------------------------------- camera
  var lo = data.bboxMin, hi = data.bboxMax;
  var center = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2];
  var radius = Math.max(Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]) / 2, 1e-6);
  var camera = {};

  function frameDistance(aspect) {
    var half = Math.min(FOV_Y / 2, Math.atan(Math.tan(FOV_Y / 2) * aspect));
    return 1.08 * radius / Math.sin(half);
  }

  function resetCamera() {
    camera.yaw = Math.PI / 4;      // front right, as render.py's default view
    camera.pitch = 25 * Math.PI / 180;
    camera.distance = frameDistance(canvas.clientWidth / Math.max(canvas.clientHeight, 1));
  }

  function matrices(width, height) {
    var cp = Math.cos(camera.pitch), d = camera.distance;
    var eye = [center[0] + d * cp * Math.sin(camera.yaw), center[1] + d * Math.sin(camera.pitch),
               center[2] + d * cp * Math.cos(camera.yaw)];
    var near = Math.max(d - 1.6 * radius, d * 0.01), far = d + 1.6 * radius;
    return {view: lookAt(eye, center, [0, 1, 0]),
            proj: perspective(FOV_Y, width / Math.max(height, 1), near, far)};
  }

  // Flat normal of triangle t (world space), zero-length for a degenerate one.
  function faceNormal(pos, a, b, c) {
    var ux = pos[3 * b] - pos[3 * a], uy = pos[3 * b + 1] - pos[3 * a + 1],
        uz = pos[3 * b + 2] - pos[3 * a + 2];
    var vx = pos[3 * c] - pos[3 * a], vy = pos[3 * c + 1] - pos[3 * a + 1],
        vz = pos[3 * c + 2] - pos[3 * a + 2];
    return [uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx];
  }

  // Lambert shade of a (view-space) normal turned toward the camera.
  function shade(n, toEye) {
    var l = Math.hypot(n[0], n[1], n[2]);
    if (l === 0) return AMBIENT + KEY * KEY_DIR[2] + FILL * FILL_DIR[2];
    var s = (n[0] * toEye[0] + n[1] * toEye[1] + n[2] * toEye[2]) < 0 ? -1 / l : 1 / l;
    var x = n[0] * s, y = n[1] * s, z = n[2] * s;
    return AMBIENT + KEY * Math.max(0, x * KEY_DIR[0] + y * KEY_DIR[1] + z * KEY_DIR[2]) +
           FILL * Math.max(0, x * FILL_DIR[0] + y * FILL_DIR[1] + z * FILL_DIR[2]);
  }

  // ------------------------------------------------------------ WebGL renderer
  var TRI_VS = [
    "attribute vec3 aPos; attribute vec3 aNormal;",
    "uniform mat4 uView; uniform mat4 uProj;",
    "varying vec3 vView; varying vec3 vNormal;",
    "void main() {",
    "  vec4 p = uView * vec4(aPos, 1.0);",
    "  vView = p.xyz; vNormal = (uView * vec4(aNormal, 0.0)).xyz;",
    "  gl_Position = uProj * p;",
    "}"].join("\n");
  var TRI_FS = [
    "precision mediump float;",
    "varying vec3 vView; varying vec3 vNormal;",
    "uniform vec3 uColor; uniform vec3 uKey; uniform vec3 uFill; uniform vec3 uLight;",
    "void main() {",
    "  float l = length(vNormal);",
    "  vec3 n = l > 0.0 ? vNormal / l : vec3(0.0, 0.0, 1.0);",
    "  if (dot(n, -vView) < 0.0) n = -n;  // two-sided",
    "  float s = uLight.x + uLight.y * max(dot(n, uKey), 0.0)",
    "          + uLight.z * max(dot(n, uFill), 0.0);",
    "  gl_FragColor = vec4(uColor * s, 1.0);",
    "}"].join("\n");
  var WIRE_VS = [
    "attribute vec3 aP0; attribute vec3 aP1; attribute vec2 aCorner;",
    "uniform mat4 uView; uniform mat4 uProj; uniform vec2 uViewport; uniform float uHalfWidth;",
    "void main() {",
    "  vec4 c0 = uProj * uView * vec4(aP0, 1.0), c1 = uProj * uView * vec4(aP1, 1.0);",
    "  vec2 halfVp = 0.5 * uViewport;",
    "  vec2 d = c1.xy / c1.w * halfVp - c0.xy / c0.w * halfVp;",
    "  d = length(d) > 1e-6 ? normalize(d) : vec2(1.0, 0.0);",
    "  vec4 c = aCorner.x < 0.5 ? c0 : c1;",
    "  float along = aCorner.x < 0.5 ? -1.0 : 1.0;",
    "  vec2 offset = (vec2(-d.y, d.x) * aCorner.y + d * along) * uHalfWidth;",
    "  c.xy += offset / halfVp * c.w;",
    "  c.z -= 0.002 * c.w;  // in front of coplanar faces",
    "  gl_Position = c;",
    "}"].join("\n");
  var POINT_VS = [
    "attribute vec3 aPos; uniform mat4 uView; uniform mat4 uProj; uniform float uSize;",
    "void main() {",
    "  gl_Position = uProj * uView * vec4(aPos, 1.0);",
    "  gl_Position.z -= 0.004 * gl_Position.w;",
    "  gl_PointSize = uSize;",
    "}"].join("\n");
  var POINT_FS = [
    "precision mediump float; uniform vec3 uColor;",
    "void main() {",
    "  vec2 d = gl_PointCoord * 2.0 - 1.0; float r = dot(d, d);",
    "  if (r > 1.0) discard;",
    "  gl_FragColor = vec4(uColor * (r > 0.7 ? 0.6 : 1.0), 1.0);",
    "}"].join("\n");
  var FLAT_VS = [
    "attribute vec3 aPos; uniform mat4 uView; uniform mat4 uProj;",
    "void main() { gl_Position = uProj * uView * vec4(aPos, 1.0); }"].join("\n");
  var FLAT_FS = [
    "precision mediump float; uniform vec3 uColor;",
    "void main() { gl_FragColor = vec4(uColor, 1.0); }"].join("\n");

  function compile(gl, vsSource, fsSource) {
    var program = gl.createProgram();
    [[gl.VERTEX_SHADER, vsSource], [gl.FRAGMENT_SHADER, fsSource]].forEach(function (s) {
      var shader = gl.createShader(s[0]);
      gl.shaderSource(shader, s[1]);
      gl.compileShader(shader);
      if (!gl.getShaderParameter(shader, gl.COMPILE_STATUS)) {
        throw new Error("shader: " + gl.getShaderInfoLog(shader));
      }
      gl.attachShader(program, shader);
    });
    gl.linkProgram(program);
    if (!gl.getProgramParameter(program, gl.LINK_STATUS)) {
      throw new Error("program: " + gl.getProgramInfoLog(program));
    }
    var info = {program: program, attributes: {}, uniforms: {}};
    for (var i = 0; i < gl.getProgramParameter(program, gl.ACTIVE_ATTRIBUTES); i++) {
      var a = gl.getActiveAttrib(program, i).name;
      info.attributes[a] = gl.getAttribLocation(program, a);
    }
    for (var j = 0; j < gl.getProgramParameter(program, gl.ACTIVE_UNIFORMS); j++) {
      var u = gl.getActiveUniform(program, j).name;
      info.uniforms[u] = gl.getUniformLocation(program, u);
    }
    return info;
  }

  // Geometry buffers for one scene: triangle soup with flat normals, wire quads,
  // point positions and (on demand) the triangles' edges as lines.
  function soup(scene, withLines) {
    var pos = scene.positions, T = scene.triangles, W = scene.wires, Q = scene.points;
    var nt = T.length / 3, nw = W.length / 2;
    var tri = new Float32Array(nt * 18), lines = new Float32Array(withLines ? nt * 18 : 0);
    for (var t = 0; t < nt; t++) {
      var n = faceNormal(pos, T[3 * t], T[3 * t + 1], T[3 * t + 2]);
      for (var c = 0; c < 3; c++) {
        var v = T[3 * t + c], o = 18 * t + 6 * c;
        tri[o] = pos[3 * v]; tri[o + 1] = pos[3 * v + 1]; tri[o + 2] = pos[3 * v + 2];
        tri[o + 3] = n[0]; tri[o + 4] = n[1]; tri[o + 5] = n[2];
        if (withLines) {
          var w = T[3 * t + (c + 1) % 3], q = 18 * t + 6 * c;
          lines[q] = pos[3 * v]; lines[q + 1] = pos[3 * v + 1]; lines[q + 2] = pos[3 * v + 2];
          lines[q + 3] = pos[3 * w]; lines[q + 4] = pos[3 * w + 1]; lines[q + 5] = pos[3 * w + 2];
        }
      }
    }
    var corners = [[0, 1], [0, -1], [1, 1], [0, -1], [1, -1], [1, 1]];
    var wire = new Float32Array(nw * 6 * 8);
    for (var e = 0; e < nw; e++) {
      var a = W[2 * e], b = W[2 * e + 1];
      for (var k = 0; k < 6; k++) {
        var p = 48 * e + 8 * k;
        wire[p] = pos[3 * a]; wire[p + 1] = pos[3 * a + 1]; wire[p + 2] = pos[3 * a + 2];
        wire[p + 3] = pos[3 * b]; wire[p + 4] = pos[3 * b + 1]; wire[p + 5] = pos[3 * b + 2];
        wire[p + 6] = corners[k][0]; wire[p + 7] = corners[k][1];
      }
    }
    var points = new Float32Array(Q.length * 3);
    for (var i = 0; i < Q.length; i++) {
      points[3 * i] = pos[3 * Q[i]]; points[3 * i + 1] = pos[3 * Q[i] + 1];
      points[3 * i + 2] = pos[3 * Q[i] + 2];
    }
    return {tri: tri, lines: lines, wire: wire, points: points};
  }

  function WebGLRenderer(canvas) {
    var gl = canvas.getContext("webgl", {antialias: true}) ||
             canvas.getContext("experimental-webgl", {antialias: true});
    if (!gl) throw new Error("no WebGL context");
    var programs = {
      tri: compile(gl, TRI_VS, TRI_FS), wire: compile(gl, WIRE_VS, FLAT_FS),
      point: compile(gl, POINT_VS, POINT_FS), flat: compile(gl, FLAT_VS, FLAT_FS)
    };
    var buffers = {tri: gl.createBuffer(), lines: gl.createBuffer(), wire: gl.createBuffer(),
                   points: gl.createBuffer()};
    var counts = {tri: 0, lines: 0, wire: 0, points: 0};
    var sizeRange = gl.getParameter(gl.ALIASED_POINT_SIZE_RANGE);
    var linesFor = null;

    function upload(name, array, floatsPerVertex) {
      gl.bindBuffer(gl.ARRAY_BUFFER, buffers[name]);
      gl.bufferData(gl.ARRAY_BUFFER, array, gl.DYNAMIC_DRAW);
      counts[name] = array.length / floatsPerVertex;
    }

    this.name = "WebGL";
    this.setScene = function (scene, withLines) {
      var s = soup(scene, withLines);
      upload("tri", s.tri, 6);
      upload("wire", s.wire, 8);
      upload("points", s.points, 3);
      upload("lines", s.lines, 3);
      linesFor = withLines ? scene : null;
    };
    this.hasLines = function (scene) { return linesFor === scene; };

    function use(info, m, color) {
      gl.useProgram(info.program);
      gl.uniformMatrix4fv(info.uniforms.uView, false, m.view);
      gl.uniformMatrix4fv(info.uniforms.uProj, false, m.proj);
      gl.uniform3fv(info.uniforms.uColor, color);
    }

    function attributes(info, name, layout) {  // layout: [[attribute, size], ...]
      gl.bindBuffer(gl.ARRAY_BUFFER, buffers[name]);
      var stride = layout.reduce(function (s, l) { return s + l[1]; }, 0) * 4, offset = 0;
      layout.forEach(function (l) {
        var loc = info.attributes[l[0]];
        gl.enableVertexAttribArray(loc);
        gl.vertexAttribPointer(loc, l[1], gl.FLOAT, false, stride, offset);
        offset += l[1] * 4;
      });
      return function () {
        layout.forEach(function (l) { gl.disableVertexAttribArray(info.attributes[l[0]]); });
      };
    }

    this.draw = function (showLines) {
      var w = canvas.width, h = canvas.height, m = matrices(w, h);
      var dpr = w / Math.max(canvas.clientWidth, 1);
      gl.viewport(0, 0, w, h);
      gl.clearColor(1, 1, 1, 1);
      gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
      gl.enable(gl.DEPTH_TEST);
      gl.depthFunc(gl.LEQUAL);
      var done;
      if (counts.tri) {
        var t = programs.tri;
        use(t, m, SURFACE);
        gl.uniform3fv(t.uniforms.uKey, KEY_DIR);
        gl.uniform3fv(t.uniforms.uFill, FILL_DIR);
        gl.uniform3fv(t.uniforms.uLight, [AMBIENT, KEY, FILL]);
        gl.enable(gl.POLYGON_OFFSET_FILL);
        gl.polygonOffset(1, 1);
        done = attributes(t, "tri", [["aPos", 3], ["aNormal", 3]]);
        gl.drawArrays(gl.TRIANGLES, 0, counts.tri);
        done();
        gl.disable(gl.POLYGON_OFFSET_FILL);
      }
      if (showLines && counts.lines) {
        use(programs.flat, m, WIRE_LINE);
        done = attributes(programs.flat, "lines", [["aPos", 3]]);
        gl.drawArrays(gl.LINES, 0, counts.lines);
        done();
      }
      if (counts.wire) {
        var wp = programs.wire;
        use(wp, m, EDGE);
        gl.uniform2f(wp.uniforms.uViewport, w, h);
        gl.uniform1f(wp.uniforms.uHalfWidth, 0.5 * WIRE_PX * dpr);
        done = attributes(wp, "wire", [["aP0", 3], ["aP1", 3], ["aCorner", 2]]);
        gl.drawArrays(gl.TRIANGLES, 0, counts.wire);
        done();
      }
      if (counts.points) {
        var pp = programs.point;
        use(pp, m, POINT);
        gl.uniform1f(pp.uniforms.uSize, Math.min(POINT_PX * dpr, sizeRange[1]));
        done = attributes(pp, "points", [["aPos", 3]]);
        gl.drawArrays(gl.POINTS, 0, counts.points);
        done();
      }
    };
  }

  // -------------------------------------------------------- Canvas 2D renderer
  function Canvas2DRenderer(canvas) {
    var ctx = canvas.getContext("2d");
    if (!ctx) throw new Error("no 2D context");
    var scene = null, styles = {};
    this.name = "Canvas 2D";
    this.setScene = function (s) { scene = s; };
    this.hasLines = function (s) { return scene === s; };

    function style(rgb, s) {  // cached CSS colour of rgb * s, s quantized
      var q = Math.round(Math.min(s, 1.5) * 200), key = rgb.join() + q;
      if (!styles[key]) {
        var f = q / 200;
        styles[key] = "rgb(" + rgb.map(function (c) {
          return Math.min(255, Math.round(c * f * 255));
        }).join(",") + ")";
      }
      return styles[key];
    }

    this.draw = function (showLines) {
      var w = canvas.width, h = canvas.height, m = matrices(w, h);
      var dpr = w / Math.max(canvas.clientWidth, 1);
      ctx.setTransform(1, 0, 0, 1, 0, 0);
      ctx.fillStyle = "#fff";
      ctx.fillRect(0, 0, w, h);
      if (!scene) return;
      var pos = scene.positions, k = scene.k, T = scene.triangles, W = scene.wires,
          Q = scene.points;
      var view = new Float32Array(4 * k), clip = new Float32Array(4),
          screen = new Float32Array(2 * k);
      for (var v = 0; v < k; v++) {
        transform(m.view, pos[3 * v], pos[3 * v + 1], pos[3 * v + 2], view, 4 * v);
        transform(m.proj, view[4 * v], view[4 * v + 1], view[4 * v + 2], clip, 0);
        screen[2 * v] = (clip[0] / clip[3] + 1) * 0.5 * w;
        screen[2 * v + 1] = (1 - clip[1] / clip[3]) * 0.5 * h;
      }
      // one list of items, drawn far to near: triangles, then wires, then points
      var nt = T.length / 3, nw = W.length / 2, total = nt + nw + Q.length;
      var depth = new Float32Array(total), order = new Uint32Array(total);
      for (var t = 0; t < nt; t++) {
        depth[t] = Math.min(view[4 * T[3 * t] + 2], view[4 * T[3 * t + 1] + 2],
                            view[4 * T[3 * t + 2] + 2]);
      }
      for (var e = 0; e < nw; e++) {
        depth[nt + e] = (view[4 * W[2 * e] + 2] + view[4 * W[2 * e + 1] + 2]) / 2 + 1e-3 * radius;
      }
      for (var p = 0; p < Q.length; p++) depth[nt + nw + p] = view[4 * Q[p] + 2] + 2e-3 * radius;
      for (var i = 0; i < total; i++) order[i] = i;
      // farthest first (view z is negative ahead); a triangle goes by its farthest corner,
      // which orders the long thin faces of boxes better than the centroid does
      order.sort(function (a, b) { return depth[a] - depth[b]; });

      ctx.lineJoin = "round";
      ctx.lineCap = "round";
      for (var j = 0; j < total; j++) {
        var item = order[j];
        if (item < nt) {
          var a = T[3 * item], b = T[3 * item + 1], c = T[3 * item + 2];
          var nrm = viewNormal(view, a, b, c);
          var fill = style(SURFACE, shade(nrm, [-view[4 * a], -view[4 * a + 1], -view[4 * a + 2]]));
          ctx.beginPath();
          ctx.moveTo(screen[2 * a], screen[2 * a + 1]);
          ctx.lineTo(screen[2 * b], screen[2 * b + 1]);
          ctx.lineTo(screen[2 * c], screen[2 * c + 1]);
          ctx.closePath();
          ctx.fillStyle = fill;
          ctx.fill();
          ctx.strokeStyle = showLines ? style(WIRE_LINE, 1) : fill;  // hides seams
          ctx.lineWidth = showLines ? dpr : 0.8 * dpr;
          ctx.stroke();
        } else if (item < nt + nw) {
          var u = W[2 * (item - nt)], x = W[2 * (item - nt) + 1];
          ctx.beginPath();
          ctx.moveTo(screen[2 * u], screen[2 * u + 1]);
          ctx.lineTo(screen[2 * x], screen[2 * x + 1]);
          ctx.strokeStyle = style(EDGE, 1);
          ctx.lineWidth = WIRE_PX * dpr;
          ctx.stroke();
        } else {
          var q = Q[item - nt - nw];
          ctx.beginPath();
          ctx.arc(screen[2 * q], screen[2 * q + 1], 0.5 * POINT_PX * dpr, 0, 2 * Math.PI);
          ctx.fillStyle = style(POINT, 1);
          ctx.fill();
          ctx.strokeStyle = style(POINT, 0.6);
          ctx.lineWidth = 1.5 * dpr;
          ctx.stroke();
        }
      }
    };

    function viewNormal(view, a, b, c) {
      var u = [view[4 * b] - view[4 * a], view[4 * b + 1] - view[4 * a + 1],
               view[4 * b + 2] - view[4 * a + 2]];
      var w = [view[4 * c] - view[4 * a], view[4 * c + 1] - view[4 * a + 1],
               view[4 * c + 2] - view[4 * a + 2]];
      return cross3(u, w);
    }
  }

  // ------------------------------------------------------------------ page
  var canvas = document.getElementById("view");
  var slider = document.getElementById("slider"), label = document.getElementById("label");
  var playButton = document.getElementById("play");
  var wireframe = document.getElementById("wireframe");
  var renderer;
  try {
    renderer = new WebGLRenderer(canvas);
  } catch (err) {
    var fresh = canvas.cloneNode(false);  // a canvas that never had a WebGL context
    canvas.parentNode.replaceChild(fresh, canvas);
    canvas = fresh;
    renderer = new Canvas2DRenderer(canvas);
  }
  document.getElementById("renderer").textContent =
    renderer.name === "WebGL" ? "renderer: WebGL" : "renderer: Canvas 2D (no WebGL)";
  document.getElementById("title").textContent = data.title;
  document.title = data.title;
  slider.max = String(N);
  slider.disabled = N < 2;

  var state = {k: 0, scene: null, playing: false, playLevel: 1, holdUntil: 0, last: 0};
  // a lost WebGL context (GPU reset, too many pages) comes back as a new renderer
  var contextLost = false;
  canvas.addEventListener("webglcontextlost", function (event) {
    event.preventDefault();  // without this the browser never restores it
    contextLost = true;
  });
  canvas.addEventListener("webglcontextrestored", function () {
    contextLost = false;
    renderer = new WebGLRenderer(canvas);
    if (state.scene) renderer.setScene(state.scene, wireframe.checked);
    requestDraw();
  });
  var framePending = false;

  function draw() {
    framePending = false;
    if (contextLost) return;
    if (wireframe.checked && !renderer.hasLines(state.scene)) {
      renderer.setScene(state.scene, true);
    }
    renderer.draw(wireframe.checked);
  }

  function requestDraw() {
    if (!framePending) {
      framePending = true;
      requestAnimationFrame(draw);
    }
  }

  function setLevel(k) {
    k = Math.max(1, Math.min(N, Math.round(Number(k)) || 1));
    if (k === state.k) return;
    state.k = k;
    state.scene = sceneAt(k);
    if (!contextLost) renderer.setScene(state.scene, wireframe.checked);
    slider.value = String(k);
    label.textContent = k + " / " + N + " vertices, " + state.scene.triangles.length / 3 +
      " triangles, " + state.scene.nEdges + " edges";
    draw();
  }

  function resize() {
    var dpr = window.devicePixelRatio || 1;
    var w = Math.max(1, Math.round(canvas.clientWidth * dpr)),
        h = Math.max(1, Math.round(canvas.clientHeight * dpr));
    if (canvas.width !== w || canvas.height !== h) {
      canvas.width = w;
      canvas.height = h;
    }
  }

  // play: refine at max(8, a k) vertices per second, so small and large complexes
  // both take a few seconds; hold the full complex a moment, then start again at 1
  var growth = Math.log(Math.max(N, 2)) / 5;

  function tick(now) {
    if (!state.playing) return;
    var dt = Math.min(0.1, (now - state.last) / 1000);
    state.last = now;
    if (state.holdUntil) {
      if (now >= state.holdUntil) {
        state.holdUntil = 0;
        state.playLevel = 1;
        setLevel(1);
      }
    } else {
      state.playLevel = Math.min(N, state.playLevel + Math.max(8, growth * state.playLevel) * dt);
      setLevel(Math.floor(state.playLevel));
      if (state.playLevel >= N) state.holdUntil = now + 1200;
    }
    requestAnimationFrame(tick);
  }

  function play() {
    if (state.playing || N < 2) return;
    state.playing = true;
    state.playLevel = state.k >= N ? 1 : state.k;
    state.holdUntil = 0;
    if (state.k >= N) setLevel(1);
    playButton.textContent = "Pause";
    state.last = performance.now();
    requestAnimationFrame(tick);
  }

  function pause() {
    state.playing = false;
    playButton.textContent = "Play";
  }

  // orbit: drag rotates, wheel zooms, double-click frames the mesh again
  var drag = null;
  function onPointerDown(ev) {
    drag = {x: ev.clientX, y: ev.clientY, id: ev.pointerId};
    canvas.setPointerCapture(ev.pointerId);
    canvas.classList.add("dragging");
  }
  function onPointerMove(ev) {
    if (!drag || ev.pointerId !== drag.id) return;
    camera.yaw -= (ev.clientX - drag.x) * 0.008;
    camera.pitch = Math.max(-1.55, Math.min(1.55, camera.pitch + (ev.clientY - drag.y) * 0.008));
    drag.x = ev.clientX;
    drag.y = ev.clientY;
    requestDraw();
  }
  function onPointerUp(ev) {
    if (drag && ev.pointerId === drag.id) {
      drag = null;
      canvas.classList.remove("dragging");
    }
  }
  function onWheel(ev) {
    ev.preventDefault();
    var step = ev.deltaMode === 1 ? ev.deltaY * 16 : ev.deltaY;
    camera.distance = Math.max(radius * 0.05, Math.min(radius * 50,
      camera.distance * Math.exp(step * 0.0015)));
    requestDraw();
  }
  function onKey(ev) {
    if (ev.target === slider || ev.altKey || ev.ctrlKey || ev.metaKey) return;
    if (ev.key === "ArrowLeft" || ev.key === "ArrowRight") {
      pause();
      setLevel(state.k + (ev.key === "ArrowRight" ? 1 : -1));
      ev.preventDefault();
    } else if (ev.key === " " && ev.target.tagName !== "BUTTON" && ev.target.tagName !== "INPUT") {
      if (state.playing) pause(); else play();
      ev.preventDefault();
    }
  }
  function levelFromHash() {
    var match = /(?:^#|&)v=(\d+)/.exec(location.hash);
    return match ? Number(match[1]) : null;
  }

  canvas.addEventListener("pointerdown", onPointerDown);
  canvas.addEventListener("pointermove", onPointerMove);
  canvas.addEventListener("pointerup", onPointerUp);
  canvas.addEventListener("pointercancel", onPointerUp);
  canvas.addEventListener("wheel", onWheel, {passive: false});
  canvas.addEventListener("dblclick", function () { resetCamera(); requestDraw(); });
  document.getElementById("reset").addEventListener("click", function () {
    resetCamera();
    requestDraw();
  });
  slider.addEventListener("input", function () { pause(); setLevel(slider.value); });
  playButton.addEventListener("click", function () {
    if (state.playing) pause(); else play();
  });
  wireframe.addEventListener("change", requestDraw);
  window.addEventListener("keydown", onKey);
  window.addEventListener("resize", function () { resize(); requestDraw(); });
  window.addEventListener("hashchange", function () {
    var k = levelFromHash();
    if (k !== null) { pause(); setLevel(k); }
  });

  resize();
  resetCamera();
  setLevel(levelFromHash() || data.initialVertices);
  window.armeshViewer = {
    setLevel: function (k) { pause(); setLevel(k); return state.k; },
    play: play,
    pause: pause,
    get level() { return state.k; },
    get playing() { return state.playing; },
    nVertices: N,
    renderer: renderer.name === "WebGL" ? "webgl" : "2d",
    ready: true
  };
}());
