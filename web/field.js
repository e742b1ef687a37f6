// The field view: world millimetres (x right, y up) on a canvas, with zoom,
// pan, a grid, the robot to scale (its geometry from GET /api/robot), its
// trail, the reference and the path editor. Other modules use its methods.
// Headings are degrees counter-clockwise from world +y, as everywhere.

const TRAIL_MAX = 6000;
/// Screen distance of a waypoint's heading handle from the waypoint, px.
const HANDLE_PX = 30;

/// The unit vector the robot faces at heading `deg`.
const facing = deg => ({ x: -Math.sin(deg * Math.PI / 180), y: Math.cos(deg * Math.PI / 180) });
/// The heading that faces along world vector `d`.
const headingOf = d => {
  const h = Math.atan2(d.y, d.x) * 180 / Math.PI - 90;
  return ((h + 540) % 360) - 180;
};

export class Field {
  #layers = { editor: [], headings: null, curve: null, marks: [], reference: null, target: null, trail: [], robot: null, replay: null, hover: -1, velocity: null, goto: null, model: null };
  #shape = null; // robot outline, wheels and mice, robot frame (mm)

  constructor(canvas) {
    this.c = canvas;
    this.scale = 1.2; // px per mm
    this.center = { x: 0, y: 0 }; // world point at the canvas centre
    this.follow = true;
    this.editing = true;
    /// Right-click is "go here" (the Drive tab).
    this.goingTo = false;
    this.handlers = {};
    this._drag = null;
    this._bind();
  }

  on(name, fn) { this.handlers[name] = fn; }

  /// The robot to draw, from GET /api/robot.
  setRobot(robot) {
    const w = robot.description.wheels;
    const hw = w.half_track_mm, hl = w.half_wheelbase_mm;
    const wheelR = w.diameter_mm / 2, wheelW = Math.max(10, wheelR * 0.8);
    this.#shape = {
      body: { w: 2 * hw + 2 * wheelW + 10, l: 2 * hl + 2 * wheelR + 10 },
      wheels: robot.wheels_mm,
      wheel: { r: wheelR, w: wheelW },
      mice: robot.mice_mm,
    };
  }

  setPose(pose) { this.#layers.robot = pose; }
  /// The shadow twin's prediction (a pose like the robot's), drawn as a ghost; null hides it.
  setModel(pose) { this.#layers.model = pose; }
  /// Teleop's commanded and measured velocity (robot frame, mm/s), drawn
  /// as arrows from the robot; null for none.
  setVelocity(commanded, measured) { this.#layers.velocity = commanded || measured ? { commanded, measured } : null; }
  setTarget(p) { this.#layers.target = p; }
  /// The go-to marker (`{x, y, heading_deg}`), or null.
  setGoto(p) { this.#layers.goto = p; }
  setReference(points) { this.#layers.reference = points; }
  /// The editor's waypoints; `headings` (one per point, a number or null)
  /// shows a heading handle on each, or pass null for none.
  setEditor(points, headings = null) { this.#layers.editor = points; this.#layers.headings = headings; }
  /// What the daemon says the path will be: the `curve` the robot follows
  /// (null: the waypoints' polyline) and heading `marks` [[x, y, deg], …].
  setPreview(curve, marks) { this.#layers.curve = curve; this.#layers.marks = marks || []; }
  /// Where the heading handle of waypoint `i` is drawn, screen px.
  handleAt(i) {
    const p = this.#layers.editor[i], h = this.#layers.headings?.[i];
    const s = this.worldToScreen(p), f = facing(h ?? 0);
    return { x: s.x + f.x * HANDLE_PX, y: s.y - f.y * HANDLE_PX };
  }
  clearTrail() { this.#layers.trail = []; }
  lastTrail() { return this.#layers.trail.slice(-1); }
  reference() { return this.#layers.reference || []; }

  /// Adds the robot's position to its trail (skipping sub-0.3 mm moves).
  pushTrail(p) {
    const t = this.#layers.trail;
    const last = t[t.length - 1];
    if (!last || Math.hypot(last.x - p.x, last.y - p.y) > 0.3) {
      t.push(p);
      if (t.length > TRAIL_MAX) t.splice(0, t.length - TRAIL_MAX);
    }
  }

  /// A stored run shown instead of the live robot: `{ path, reference, robot }`, or null.
  setReplay(replay) { this.#layers.replay = replay; }

  worldToScreen(p) {
    const w = this.c.clientWidth, h = this.c.clientHeight;
    return { x: w / 2 + (p.x - this.center.x) * this.scale, y: h / 2 - (p.y - this.center.y) * this.scale };
  }

  screenToWorld(s) {
    const w = this.c.clientWidth, h = this.c.clientHeight;
    return { x: this.center.x + (s.x - w / 2) / this.scale, y: this.center.y - (s.y - h / 2) / this.scale };
  }

  fit(points) {
    const pts = points.filter(Boolean);
    if (!pts.length) { this.center = { x: 0, y: 0 }; this.scale = 1.2; return; }
    const xs = pts.map(p => p.x), ys = pts.map(p => p.y);
    const [x0, x1, y0, y1] = [Math.min(...xs), Math.max(...xs), Math.min(...ys), Math.max(...ys)];
    this.center = { x: (x0 + x1) / 2, y: (y0 + y1) / 2 };
    const w = this.c.clientWidth, h = this.c.clientHeight;
    const span = Math.max(x1 - x0 + 400, y1 - y0 + 400);
    this.scale = Math.min(w, h) / span;
  }

  _event(e) {
    const r = this.c.getBoundingClientRect();
    const s = { x: e.clientX - r.left, y: e.clientY - r.top };
    return { s, w: this.screenToWorld(s) };
  }

  /// The editor point whose screen position `at(i)` is nearest to `s`
  /// within `px`, or -1.
  _nearest(s, at, px) {
    let best = -1, bd = px;
    this.#layers.editor.forEach((_, i) => {
      const q = at(i);
      const d = Math.hypot(q.x - s.x, q.y - s.y);
      if (d < bd) { bd = d; best = i; }
    });
    return best;
  }

  _nearestVertex(s) { return this._nearest(s, i => this.worldToScreen(this.#layers.editor[i]), 10); }

  _nearestHandle(s) { return this.#layers.headings ? this._nearest(s, i => this.handleAt(i), 9) : -1; }

  _bind() {
    const c = this.c;
    c.addEventListener('contextmenu', e => e.preventDefault());
    c.addEventListener('wheel', e => {
      e.preventDefault();
      const { s, w } = this._event(e);
      const k = Math.exp(-e.deltaY * 0.0015);
      this.scale = Math.min(40, Math.max(0.05, this.scale * k));
      const after = this.screenToWorld(s);
      this.center.x += w.x - after.x;
      this.center.y += w.y - after.y;
      this.follow = false;
    }, { passive: false });
    c.addEventListener('pointerdown', e => {
      const { s, w } = this._event(e);
      const v = this.editing ? this._nearestVertex(s) : -1;
      if (this.editing && v >= 0 && (e.shiftKey || e.button === 2)) {
        this.handlers.remove?.(v);
        return;
      }
      c.setPointerCapture(e.pointerId);
      if (this.goingTo && !this.editing && e.button === 2) {
        this._drag = { kind: 'goto', world: w, heading: null };
        this.#layers.goto = { x: w.x, y: w.y, heading_deg: null };
        return;
      }
      const hd = this.editing && e.button === 0 ? this._nearestHandle(s) : -1;
      if (hd >= 0) this._drag = { kind: 'heading', index: hd, moved: false };
      else if (this.editing && v >= 0 && e.button === 0) this._drag = { kind: 'vertex', index: v, moved: false };
      else this._drag = { kind: 'pan', start: s, center: { ...this.center }, moved: false, world: w, button: e.button };
    });
    c.addEventListener('pointermove', e => {
      const { s, w } = this._event(e);
      this.handlers.cursor?.(w);
      const d = this._drag;
      if (!d) { this.#layers.hover = this.editing ? this._nearestVertex(s) : -1; return; }
      if (d.kind === 'goto') {
        const to = { x: w.x - d.world.x, y: w.y - d.world.y };
        // Dragged a little: the heading at the target points along the drag.
        d.heading = Math.hypot(to.x, to.y) * this.scale > 8 ? Math.round(headingOf(to)) : null;
        this.#layers.goto = { x: d.world.x, y: d.world.y, heading_deg: d.heading };
      } else if (d.kind === 'vertex') {
        d.moved = true;
        this.handlers.move?.(d.index, w);
      } else if (d.kind === 'heading') {
        const p = this.#layers.editor[d.index];
        const to = { x: w.x - p.x, y: w.y - p.y };
        if (Math.hypot(to.x, to.y) * this.scale > 4) {
          d.moved = true;
          this.handlers.heading?.(d.index, Math.round(headingOf(to)));
        }
      } else {
        const dx = s.x - d.start.x, dy = s.y - d.start.y;
        if (Math.hypot(dx, dy) > 4) d.moved = true;
        if (d.moved) {
          this.center = { x: d.center.x - dx / this.scale, y: d.center.y + dy / this.scale };
          this.follow = false;
        }
      }
    });
    c.addEventListener('pointerup', () => {
      const d = this._drag;
      this._drag = null;
      if (!d) return;
      if (d.kind === 'goto') { this.handlers.goto?.(d.world, d.heading); return; }
      if (d.kind === 'pan' && !d.moved && d.button === 0 && this.editing) this.handlers.add?.(d.world);
      if ((d.kind === 'vertex' || d.kind === 'heading') && d.moved) this.handlers.moved?.();
    });
  }

  draw() {
    const c = this.c;
    const dpr = window.devicePixelRatio || 1;
    const w = c.clientWidth, h = c.clientHeight;
    if (c.width !== Math.round(w * dpr) || c.height !== Math.round(h * dpr)) {
      c.width = Math.round(w * dpr); c.height = Math.round(h * dpr);
    }
    const g = c.getContext('2d');
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.clearRect(0, 0, w, h);
    const L = this.#layers;
    if (this.follow && L.robot) this.center = { x: L.robot.x_mm, y: L.robot.y_mm };
    this._grid(g, w, h);
    if (L.reference) this._poly(g, L.reference, '#9aa3b5', 2, [6, 4]);
    if (L.editor.length) {
      // Behind a trail the path is drawn lighter, so the trail reads over it.
      const behind = L.trail.length > 1 || L.replay;
      if (L.curve) {
        // A smooth path: the waypoints' polyline faint, the curve the robot follows.
        this._poly(g, L.editor, '#1f6feb33', 1, [3, 3]);
        this._poly(g, L.curve, behind ? '#1f6feb55' : '#1f6feb', 2);
      } else {
        this._poly(g, L.editor, behind ? '#1f6feb55' : '#1f6feb', 2);
      }
      for (const [x, y, h] of L.marks) this._arrow(g, { x, y }, h, 12, '#8e44ad');
      // Handles for waypoints a user places; a generated path of hundreds
      // of vertices shows only its start (and the vertex under the mouse).
      const handles = L.editor.length <= 60;
      L.editor.forEach((p, i) => {
        if (!handles && i !== 0 && i !== L.hover) return;
        const s = this.worldToScreen(p);
        g.fillStyle = i === L.hover ? '#ff7f0e' : (i === 0 ? '#2e7d32' : '#1f6feb');
        g.beginPath(); g.arc(s.x, s.y, i === L.hover ? 6 : 4, 0, 7); g.fill();
        if (handles) { g.fillStyle = '#335'; g.font = '10px sans-serif'; g.fillText(String(i + 1), s.x + 6, s.y - 6); }
      });
      // Heading handles: filled where the waypoint has a heading, hollow
      // (pointing at 0°) where the heading is interpolated.
      if (L.headings && handles) {
        L.editor.forEach((p, i) => {
          const s = this.worldToScreen(p), q = this.handleAt(i), set = L.headings[i] != null;
          g.strokeStyle = set ? '#8e44ad' : '#8e44ad66'; g.lineWidth = 1.5; g.setLineDash(set ? [] : [2, 2]);
          g.beginPath(); g.moveTo(s.x, s.y); g.lineTo(q.x, q.y); g.stroke(); g.setLineDash([]);
          g.beginPath(); g.arc(q.x, q.y, 5, 0, 7);
          if (set) { g.fillStyle = '#8e44ad'; g.fill(); } else { g.fillStyle = '#fff'; g.fill(); g.stroke(); }
        });
      }
    }
    // The robot under its trail, so the trail stays readable at any zoom.
    const robot = L.replay?.robot || L.robot;
    if (L.model && !L.replay && this.#shape) this._ghost(g, L.model);
    if (robot && this.#shape) this._robot(g, robot);
    if (L.trail.length > 1 && !L.replay) this._trail(g, L.trail);
    if (L.replay) {
      if (L.replay.reference) this._poly(g, L.replay.reference, '#9aa3b5', 2, [6, 4]);
      this._trail(g, L.replay.path);
    }
    if (L.goto) {
      const s = this.worldToScreen(L.goto);
      g.strokeStyle = '#e67e22'; g.lineWidth = 2;
      g.beginPath(); g.arc(s.x, s.y, 8, 0, 7); g.stroke();
      if (L.goto.heading_deg != null) this._arrow(g, L.goto, L.goto.heading_deg, 40, '#e67e22');
    }
    if (L.velocity && L.robot) this._velocity(g, L.robot, L.velocity);
    if (L.target) {
      const s = this.worldToScreen(L.target);
      g.strokeStyle = '#2ca02c'; g.lineWidth = 2;
      g.beginPath(); g.arc(s.x, s.y, 6, 0, 7); g.moveTo(s.x - 9, s.y); g.lineTo(s.x + 9, s.y); g.moveTo(s.x, s.y - 9); g.lineTo(s.x, s.y + 9); g.stroke();
      // The heading reference: the way the robot should face.
      if (L.target.heading_deg != null) this._arrow(g, L.target, L.target.heading_deg, 40, '#2ca02c');
    }
  }

  /// Teleop's velocities from the robot: commanded (dashed blue) and
  /// measured (green), 2 s of travel long, the turn as an arc of 2 s.
  _velocity(g, pose, { commanded, measured }) {
    const h = pose.heading_deg * Math.PI / 180;
    const world = v => ({ x: v.vx_mm_s * Math.cos(h) - v.vy_mm_s * Math.sin(h), y: v.vx_mm_s * Math.sin(h) + v.vy_mm_s * Math.cos(h) });
    const s = this.worldToScreen({ x: pose.x_mm, y: pose.y_mm });
    for (const [v, color, dash] of [[commanded, '#1f6feb', [5, 3]], [measured, '#2ca02c', []]]) {
      if (!v) continue;
      const d = world(v), e = this.worldToScreen({ x: pose.x_mm + 2 * d.x, y: pose.y_mm + 2 * d.y });
      g.strokeStyle = color; g.lineWidth = 3; g.setLineDash(dash);
      g.beginPath(); g.moveTo(s.x, s.y); g.lineTo(e.x, e.y); g.stroke();
      const turn = 2 * v.omega_deg_s * Math.PI / 180;
      if (Math.abs(turn) > 0.01) {
        // Counter-clockwise on the screen is a negative canvas angle.
        g.beginPath(); g.arc(s.x, s.y, 26, -Math.PI / 2, -Math.PI / 2 - turn, turn > 0); g.stroke();
      }
      g.setLineDash([]);
    }
  }

  /// An arrow at world point `p` facing heading `deg`, `px` long on screen.
  _arrow(g, p, deg, px, color) {
    const s = this.worldToScreen(p), f = facing(deg);
    const e = { x: s.x + f.x * px, y: s.y - f.y * px };
    g.strokeStyle = color; g.fillStyle = color; g.lineWidth = 1.5;
    g.beginPath(); g.moveTo(s.x, s.y); g.lineTo(e.x, e.y); g.stroke();
    const a = Math.atan2(e.y - s.y, e.x - s.x);
    g.beginPath(); g.moveTo(e.x, e.y);
    g.lineTo(e.x - 6 * Math.cos(a - 0.45), e.y - 6 * Math.sin(a - 0.45));
    g.lineTo(e.x - 6 * Math.cos(a + 0.45), e.y - 6 * Math.sin(a + 0.45));
    g.closePath(); g.fill();
  }

  _grid(g, w, h) {
    const tl = this.screenToWorld({ x: 0, y: 0 }), br = this.screenToWorld({ x: w, y: h });
    const major = [10, 50, 100, 500, 1000, 5000].find(s => s * this.scale > 70) || 10000;
    const minor = major / 5;
    for (const [step, color] of [[minor, '#f1f2f5'], [major, '#dfe2e8']]) {
      g.strokeStyle = color; g.lineWidth = 1; g.beginPath();
      for (let x = Math.ceil(tl.x / step) * step; x <= br.x; x += step) { const s = this.worldToScreen({ x, y: 0 }).x; g.moveTo(s, 0); g.lineTo(s, h); }
      for (let y = Math.ceil(br.y / step) * step; y <= tl.y; y += step) { const s = this.worldToScreen({ x: 0, y }).y; g.moveTo(0, s); g.lineTo(w, s); }
      g.stroke();
    }
    const o = this.worldToScreen({ x: 0, y: 0 });
    g.strokeStyle = '#9aa'; g.beginPath(); g.moveTo(o.x, 0); g.lineTo(o.x, h); g.moveTo(0, o.y); g.lineTo(w, o.y); g.stroke();
    // Top right: the replay bar and the tools take the bottom and top left.
    g.fillStyle = '#889'; g.font = '11px sans-serif';
    const label = `grid ${major} mm`;
    g.fillText(label, w - 8 - g.measureText(label).width, 16);
    g.fillText('+x', w - 22, o.y - 4); g.fillText('+y', o.x + 4, 12);
  }

  /// The robot's trail: red on a white halo, readable over any path.
  _trail(g, pts) {
    this._poly(g, pts, '#ffffffcc', 4.5);
    this._poly(g, pts, '#d62728', 2);
  }

  _poly(g, pts, color, width, dash) {
    g.strokeStyle = color; g.lineWidth = width; g.setLineDash(dash || []);
    g.beginPath();
    pts.forEach((p, i) => { const s = this.worldToScreen(p); i ? g.lineTo(s.x, s.y) : g.moveTo(s.x, s.y); });
    g.stroke(); g.setLineDash([]);
  }

  /// The outline and heading of a pose the model predicts, dashed.
  _ghost(g, pose) {
    const h = pose.heading_deg * Math.PI / 180;
    const { w, l } = this.#shape.body;
    const pts = [[-w / 2, -l / 2], [w / 2, -l / 2], [w / 2, l / 2], [-w / 2, l / 2], [-w / 2, -l / 2], [0, l / 2 + 30], [w / 2, l / 2]]
      .map(([x, y]) => ({ x: pose.x_mm + x * Math.cos(h) - y * Math.sin(h), y: pose.y_mm + x * Math.sin(h) + y * Math.cos(h) }));
    this._poly(g, pts, '#8e44adaa', 1.5, [4, 3]);
  }

  _robot(g, pose) {
    // heading_deg is counter-clockwise from world +y.
    const h = pose.heading_deg * Math.PI / 180;
    const toWorld = (rx, ry) => ({ x: pose.x_mm + rx * Math.cos(h) - ry * Math.sin(h), y: pose.y_mm + rx * Math.sin(h) + ry * Math.cos(h) });
    const shape = (pts, fill, stroke) => {
      g.beginPath();
      pts.map(([x, y]) => this.worldToScreen(toWorld(x, y))).forEach((s, i) => i ? g.lineTo(s.x, s.y) : g.moveTo(s.x, s.y));
      g.closePath();
      if (fill) { g.fillStyle = fill; g.fill(); }
      if (stroke) { g.strokeStyle = stroke; g.lineWidth = 1.5; g.stroke(); }
    };
    const { body, wheels, wheel, mice } = this.#shape;
    const { w, l } = body;
    shape([[-w / 2, -l / 2], [w / 2, -l / 2], [w / 2, l / 2], [-w / 2, l / 2]], '#1f6feb14', '#1f6feb99');
    wheels.forEach(([x, y], i) => {
      const hw = wheel.w / 2, r = wheel.r;
      shape([[x - hw, y - r], [x + hw, y - r], [x + hw, y + r], [x - hw, y + r]], '#3338', null);
      // The number on the wheel when it is big enough, else beside it, outside the body.
      const big = 2 * r * this.scale >= 14;
      const at = big ? toWorld(x, y) : toWorld(x + Math.sign(x || 1) * (hw + 8 / this.scale), y);
      const s = this.worldToScreen(at);
      g.font = 'bold 10px sans-serif'; g.fillStyle = big ? '#fff' : '#1d2330';
      g.fillText(String(i + 1), s.x - 3, s.y + 4);
    });
    shape([[0, l / 2 + 40], [-18, l / 2 + 5], [18, l / 2 + 5]], '#1f6feb', null); // heading arrow
    for (const [x, y] of mice) {
      const s = this.worldToScreen(toWorld(x, y));
      g.fillStyle = '#ff7f0e'; g.beginPath(); g.arc(s.x, s.y, 3, 0, 7); g.fill();
    }
  }
}
