//! Headless rendering of mxt worlds (docs/render.md).
//!
//! A [`Renderer`] is built once per model: it meshes every visible geom
//! (plane with a grid, sphere, capsule, ellipsoid, cylinder, box) in its own
//! frame and opens a wgpu device on the Vulkan backend (the GPU, or Mesa's
//! lavapipe without one). [`Renderer::render`] then draws one [`View`], the
//! geoms' world frames after kinematics plus goal [`Marker`]s, into an
//! offscreen texture with a depth buffer and reads back an RGB [`Image`].
//! The camera tracks the agent's root body (MuJoCo's `trackcom`) at a fixed
//! azimuth and elevation, or looks at a fixed point. Lighting is one
//! directional light and ambient (Lambert); nothing depends on time or
//! randomness, so the same view gives the same pixels on the same driver.
//!
//! [`env`] builds views of `mxt_env::Env`s (goal markers included) and
//! [`encode`] writes frames as GIF, PNG files or MP4 (through ffmpeg).

pub mod encode;
pub mod env;
mod gpu;
pub mod mesh;

use mxt_math::{add, cross, dot, mat_vec, norm, normalize, quat2mat, scale, sub, Vec3};
use mxt_scene::scene::{GeomType, Scene};
use mxt_sim::{Data, Model};

pub use encode::{FrameSink, Output};
pub use mesh::Mesh;

/// The largest width or height a renderer accepts (pixels).
pub const MAX_SIZE: u32 = 4096;

/// Why a render failed. Bad input is an error value, never a panic.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// wgpu found no Vulkan device.
    #[error("render: no Vulkan adapter: {0} (without a GPU, install Mesa's lavapipe: `apt-get install mesa-vulkan-drivers`)")]
    NoAdapter(String),
    /// A size, camera setting or view that cannot be rendered.
    #[error("render: {0}")]
    Invalid(String),
    /// The device refused or lost the work.
    #[error("render: the graphics device failed: {0}")]
    Device(String),
    /// Reading or writing a file.
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
    /// Encoding or decoding an image format.
    #[error("{0}")]
    Encode(String),
}

/// Results of this crate.
pub type Result<T> = std::result::Result<T, RenderError>;

fn invalid(msg: impl Into<String>) -> RenderError {
    RenderError::Invalid(msg.into())
}

/// How each geom looks: colour and whether it is drawn, in model geom order.
#[derive(Clone, Debug, PartialEq)]
pub struct Appearance {
    pub rgba: Vec<[f32; 4]>,
    pub visible: Vec<bool>,
}

impl Appearance {
    /// The scene's geom colours; geoms of group 3 and above, and fully
    /// transparent ones, are hidden (as MuJoCo's viewer hides them by default).
    /// The model built from `scene` numbers its geoms in the same order.
    pub fn of_scene(scene: &Scene) -> Appearance {
        let geoms: Vec<_> = scene.bodies.iter().flat_map(|b| &b.geoms).collect();
        Appearance {
            rgba: geoms.iter().map(|g| g.rgba.map(|c| c as f32)).collect(),
            visible: geoms.iter().map(|g| g.group < 3 && g.rgba[3] > 0.0).collect(),
        }
    }

    /// Every geom grey and visible (for a model without its scene).
    pub fn grey(model: &Model) -> Appearance {
        Appearance { rgba: vec![[0.5, 0.5, 0.5, 1.0]; model.ngeom], visible: vec![true; model.ngeom] }
    }

    /// The same, with every geom of `bodies` hidden (the image test's
    /// counter-example: a frame without the agent).
    pub fn hiding_bodies(mut self, model: &Model, bodies: &[usize]) -> Appearance {
        for (g, v) in self.visible.iter_mut().enumerate() {
            if bodies.contains(&model.geom_bodyid[g]) {
                *v = false;
            }
        }
        self
    }
}

/// Where the camera looks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CameraMode {
    /// At the tracked body (the agent's root) in every frame.
    Track,
    /// At the tracked body's position in the model's reference pose.
    Fixed,
}

/// An orbit camera: it looks at a point from `distance` metres, turned
/// `azimuth` degrees about z (0 looks along +x, 90 along +y) and
/// `elevation` degrees (negative looks down), as MuJoCo's free camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub mode: CameraMode,
    /// Metres from the point looked at; `None`: from the agent's size.
    pub distance: Option<f64>,
    pub azimuth: f64,
    pub elevation: f64,
    /// Vertical field of view, degrees.
    pub fovy: f64,
}

impl Default for Camera {
    fn default() -> Camera {
        Camera { mode: CameraMode::Track, distance: None, azimuth: 135.0, elevation: -25.0, fovy: 45.0 }
    }
}

/// Image size and camera of a renderer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Options {
    pub width: u32,
    pub height: u32,
    pub camera: Camera,
}

impl Default for Options {
    fn default() -> Options {
        Options { width: 320, height: 240, camera: Camera::default() }
    }
}

impl Options {
    /// An error for a size or camera this crate cannot render.
    pub fn check(&self) -> Result<()> {
        for (what, v) in [("width", self.width), ("height", self.height)] {
            if v == 0 || v > MAX_SIZE {
                return Err(invalid(format!("{what} {v}: must be 1 to {MAX_SIZE} pixels")));
            }
        }
        let c = &self.camera;
        if let Some(d) = c.distance {
            if !(d.is_finite() && d > 0.0 && d <= 1000.0) {
                return Err(invalid(format!("camera distance {d}: must be above 0 and at most 1000 m")));
            }
        }
        if !c.azimuth.is_finite() {
            return Err(invalid(format!("camera azimuth {}: must be a finite number of degrees", c.azimuth)));
        }
        if !(c.elevation.is_finite() && c.elevation.abs() <= 89.0) {
            return Err(invalid(format!("camera elevation {}: must be between -89 and 89 degrees", c.elevation)));
        }
        if !(c.fovy.is_finite() && c.fovy >= 1.0 && c.fovy <= 160.0) {
            return Err(invalid(format!("camera field of view {}: must be between 1 and 160 degrees", c.fovy)));
        }
        Ok(())
    }
}

/// A translucent sphere drawn over the scene: a goal's success region.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Marker {
    pub pos: Vec3,
    pub radius: f64,
    pub rgba: [f32; 4],
}

/// What one frame shows: every geom's world frame (MuJoCo's `geom_xpos`,
/// 3 per geom, and row-major `geom_xmat`, 9 per geom), the point a
/// tracking camera looks at, and markers.
#[derive(Clone, Debug, PartialEq)]
pub struct View {
    pub geom_xpos: Vec<f64>,
    pub geom_xmat: Vec<f64>,
    pub track: Vec3,
    pub markers: Vec<Marker>,
}

impl View {
    /// The view of `d` after kinematics, tracking body `track_body`.
    pub fn of_data(m: &Model, d: &Data, track_body: usize) -> View {
        let b = track_body.min(m.nbody.saturating_sub(1));
        View {
            geom_xpos: d.geom_xpos.clone(),
            geom_xmat: d.geom_xmat.clone(),
            track: [d.xpos[3 * b], d.xpos[3 * b + 1], d.xpos[3 * b + 2]],
            markers: Vec::new(),
        }
    }

    /// The view of body frames alone (`xpos` and `xquat` w-x-y-z of bodies
    /// 1.., the world left out, as a rollout file's `/poses` holds them):
    /// each geom's frame is its body's composed with the geom's offset,
    /// as MuJoCo's kinematics computes it.
    pub fn of_bodies(m: &Model, xpos: &[Vec3], xquat: &[[f64; 4]], track_body: usize) -> Result<View> {
        if xpos.len() + 1 != m.nbody || xquat.len() + 1 != m.nbody {
            return Err(invalid(format!(
                "{} body positions and {} orientations for model '{}' of {} bodies besides the world",
                xpos.len(),
                xquat.len(),
                m.name,
                m.nbody - 1
            )));
        }
        let frame = |b: usize| if b == 0 { ([0.0; 3], [1.0, 0.0, 0.0, 0.0]) } else { (xpos[b - 1], xquat[b - 1]) };
        let mut v = View {
            geom_xpos: Vec::with_capacity(3 * m.ngeom),
            geom_xmat: Vec::with_capacity(9 * m.ngeom),
            track: [0.0; 3],
            markers: vec![],
        };
        for g in 0..m.ngeom {
            let (p, q) = frame(m.geom_bodyid[g]);
            let r = quat2mat(q);
            let local = [m.geom_pos[3 * g], m.geom_pos[3 * g + 1], m.geom_pos[3 * g + 2]];
            v.geom_xpos.extend_from_slice(&add(p, mat_vec(r, local)));
            let gq = [m.geom_quat[4 * g], m.geom_quat[4 * g + 1], m.geom_quat[4 * g + 2], m.geom_quat[4 * g + 3]];
            v.geom_xmat.extend_from_slice(&mat_mul(r, quat2mat(gq)));
        }
        v.track = frame(track_body.min(m.nbody - 1)).0;
        Ok(v)
    }

    /// The same view with `markers` drawn.
    pub fn with_markers(mut self, markers: Vec<Marker>) -> View {
        self.markers = markers;
        self
    }
}

fn mat_mul(a: [f64; 9], b: [f64; 9]) -> [f64; 9] {
    let mut c = [0.0; 9];
    for i in 0..3 {
        for j in 0..3 {
            c[3 * i + j] = (0..3).map(|k| a[3 * i + k] * b[3 * k + j]).sum();
        }
    }
    c
}

/// The body a tracking camera follows: the first body under the world that
/// moves freely (the agent's root: a non-mocap body with joints), else body 1.
pub fn track_body(m: &Model) -> usize {
    (1..m.nbody).find(|&b| m.body_parentid[b] == 0 && m.body_mocapid[b] < 0 && m.body_jntnum[b] > 0).unwrap_or(if m.nbody > 1 {
        1
    } else {
        0
    })
}

/// The radius of a sphere about a geom's centre that holds it.
fn bound_radius(kind: GeomType, s: Vec3) -> f64 {
    match kind {
        GeomType::Plane => 0.0,
        GeomType::Sphere => s[0],
        GeomType::Capsule => s[0] + s[1],
        GeomType::Cylinder => s[0].hypot(s[1]),
        GeomType::Ellipsoid => s[0].max(s[1]).max(s[2]),
        GeomType::Box => norm(s),
    }
}

/// How far the tracked body's tree reaches from the body in the model's
/// reference pose (at least 0.1 m): the default camera distance follows it.
fn agent_extent(m: &Model, track: usize) -> (f64, Vec3) {
    let mut d = Data::new(m);
    mxt_sim::kinematics(m, &mut d);
    let centre = [d.xpos[3 * track], d.xpos[3 * track + 1], d.xpos[3 * track + 2]];
    let root = m.body_rootid[track];
    let mut extent: f64 = 0.1;
    for g in 0..m.ngeom {
        if track == 0 || m.body_rootid[m.geom_bodyid[g]] != root {
            continue;
        }
        let p = [d.geom_xpos[3 * g], d.geom_xpos[3 * g + 1], d.geom_xpos[3 * g + 2]];
        let s = [m.geom_size[3 * g], m.geom_size[3 * g + 1], m.geom_size[3 * g + 2]];
        extent = extent.max(norm(sub(p, centre)) + bound_radius(m.geom_type[g], s));
    }
    (extent, centre)
}

/// An RGB image, 8 bits per channel, rows top to bottom.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    /// `width * height * 3` bytes.
    pub rgb: Vec<u8>,
}

impl Image {
    /// The pixel at column `x`, row `y` (from the top).
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = 3 * (y as usize * self.width as usize + x as usize);
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// The image as a PNG file's bytes.
    pub fn to_png(&self) -> Result<Vec<u8>> {
        encode::png_bytes(self)
    }

    /// An 8-bit RGB or RGBA PNG file's image (alpha dropped).
    pub fn from_png(bytes: &[u8]) -> Result<Image> {
        encode::png_decode(bytes)
    }

    /// Per channel, the largest difference to `other` and the number of
    /// pixels that differ by more than `tolerance` in some channel; an
    /// error when the sizes differ.
    pub fn compare(&self, other: &Image, tolerance: u8) -> Result<(u8, usize)> {
        if (self.width, self.height) != (other.width, other.height) {
            return Err(invalid(format!("images of {}x{} and {}x{} do not compare", self.width, self.height, other.width, other.height)));
        }
        let mut max = 0;
        let mut over = 0;
        for (a, b) in self.rgb.chunks_exact(3).zip(other.rgb.chunks_exact(3)) {
            let d = (0..3).map(|k| a[k].abs_diff(b[k])).max().unwrap_or(0);
            max = max.max(d);
            over += usize::from(d > tolerance);
        }
        Ok((max, over))
    }
}

/// A translucent thing to draw after the opaque ones: its distance to the
/// eye, frame (position, rotation and scale), the geom (`None`: a marker)
/// and colour.
type Translucent = (f64, Vec3, [f64; 9], Option<usize>, [f32; 4]);

/// Light and camera constants of the shader.
const LIGHT_DIR: Vec3 = [-0.35, 0.45, -1.0];
const AMBIENT: f32 = 0.38;
const DIFFUSE: f32 = 0.7;
const SKY: [f32; 3] = [0.62, 0.72, 0.82];
const FAR: f64 = 250.0;

/// Draws views of one model (docs/render.md).
pub struct Renderer {
    gpu: gpu::Gpu,
    opts: Options,
    /// Per geom: its mesh, colour and ground pattern, or `None` when hidden.
    geoms: Vec<Option<(Mesh, [f32; 4], bool)>>,
    marker_mesh: Mesh,
    ngeom: usize,
    track_body: usize,
    distance: f64,
    home: Vec3,
    verts: Vec<f32>,
    indices: Vec<u32>,
}

impl Renderer {
    /// A renderer of `model` as `appearance` colours it, opening a Vulkan
    /// device; an error when the options are out of range or no device is found.
    pub fn new(model: &Model, appearance: &Appearance, opts: &Options) -> Result<Renderer> {
        opts.check()?;
        if appearance.rgba.len() != model.ngeom || appearance.visible.len() != model.ngeom {
            return Err(invalid(format!(
                "the appearance has {} colours for model '{}' of {} geoms",
                appearance.rgba.len(),
                model.name,
                model.ngeom
            )));
        }
        let geoms = (0..model.ngeom)
            .map(|g| {
                let size = [model.geom_size[3 * g], model.geom_size[3 * g + 1], model.geom_size[3 * g + 2]];
                let kind = model.geom_type[g];
                appearance.visible[g].then(|| (Mesh::of_geom(kind, size), appearance.rgba[g], kind == GeomType::Plane))
            })
            .collect();
        let track = track_body(model);
        let (extent, home) = agent_extent(model, track);
        let gpu = gpu::Gpu::new(opts.width, opts.height)?;
        Ok(Renderer {
            gpu,
            opts: *opts,
            geoms,
            marker_mesh: Mesh::of_geom(GeomType::Sphere, [1.0, 0.0, 0.0]),
            ngeom: model.ngeom,
            track_body: track,
            distance: opts.camera.distance.unwrap_or((2.2 * extent + 0.6).clamp(1.0, 40.0)),
            home,
            verts: Vec::new(),
            indices: Vec::new(),
        })
    }

    /// The body the camera tracks.
    pub fn track_body(&self) -> usize {
        self.track_body
    }

    /// The camera distance in use (metres).
    pub fn distance(&self) -> f64 {
        self.distance
    }

    /// The options the renderer was built with.
    pub fn options(&self) -> &Options {
        &self.opts
    }

    /// The device's name and driver (for logs: pixels may differ between drivers).
    pub fn adapter(&self) -> &str {
        &self.gpu.adapter
    }

    /// Draws `view`: an error when its arrays do not match the model or
    /// hold non-finite numbers, or when the device fails.
    pub fn render(&mut self, view: &View) -> Result<Image> {
        let n = self.ngeom;
        if view.geom_xpos.len() != 3 * n || view.geom_xmat.len() != 9 * n {
            return Err(invalid(format!(
                "the view has {} geom positions and {} matrix entries; the model has {n} geoms",
                view.geom_xpos.len() / 3,
                view.geom_xmat.len()
            )));
        }
        if !view.track.iter().all(|v| v.is_finite()) {
            return Err(invalid("the tracked body's position is not finite (a diverged state?)"));
        }
        self.verts.clear();
        self.indices.clear();
        let mut translucent: Vec<Translucent> = Vec::new();
        let target = self.target(view);
        let eye = self.eye(target);
        for g in 0..n {
            let Some((_, rgba, _)) = &self.geoms[g] else { continue };
            let pos = [view.geom_xpos[3 * g], view.geom_xpos[3 * g + 1], view.geom_xpos[3 * g + 2]];
            let mut mat = [0.0; 9];
            mat.copy_from_slice(&view.geom_xmat[9 * g..9 * g + 9]);
            if !pos.iter().chain(&mat).all(|v| v.is_finite()) {
                return Err(invalid(format!("geom {g}'s frame is not finite (a diverged state?)")));
            }
            if rgba[3] < 1.0 {
                translucent.push((norm(sub(pos, eye)), pos, mat, Some(g), *rgba));
            } else {
                self.push_geom(g, pos, mat);
            }
        }
        let opaque = self.indices.len() as u32;
        for m in &view.markers {
            if !(m.pos.iter().all(|v| v.is_finite()) && m.radius.is_finite() && m.radius > 0.0) {
                return Err(invalid(format!(
                    "marker at {:?} of radius {}: needs a finite position and a positive radius",
                    m.pos, m.radius
                )));
            }
            let r = m.radius;
            translucent.push((norm(sub(m.pos, eye)), m.pos, [r, 0.0, 0.0, 0.0, r, 0.0, 0.0, 0.0, r], None, m.rgba));
        }
        // Far to near, so nearer translucent surfaces blend over farther ones.
        translucent.sort_by(|a, b| b.0.total_cmp(&a.0));
        for (_, pos, mat, geom, rgba) in translucent {
            match geom {
                Some(g) => self.push_geom(g, pos, mat),
                None => push_mesh(&mut self.verts, &mut self.indices, &self.marker_mesh, pos, mat, rgba, false),
            }
        }
        let globals = self.globals(eye, target);
        self.gpu.draw(&self.verts, &self.indices, opaque, &globals)
    }

    fn target(&self, view: &View) -> Vec3 {
        match self.opts.camera.mode {
            CameraMode::Track => view.track,
            CameraMode::Fixed => self.home,
        }
    }

    fn eye(&self, target: Vec3) -> Vec3 {
        let c = &self.opts.camera;
        let (az, el) = (c.azimuth.to_radians(), c.elevation.to_radians());
        let forward = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
        sub(target, scale(forward, self.distance))
    }

    fn push_geom(&mut self, g: usize, pos: Vec3, mat: [f64; 9]) {
        let Some((mesh, rgba, ground)) = &self.geoms[g] else { return };
        push_mesh(&mut self.verts, &mut self.indices, mesh, pos, mat, *rgba, *ground);
    }

    fn globals(&self, eye: Vec3, target: Vec3) -> gpu::Globals {
        let c = &self.opts.camera;
        let aspect = f64::from(self.opts.width) / f64::from(self.opts.height);
        let near = (0.02 * self.distance).clamp(0.005, 0.5);
        let view_proj = mat4_mul(perspective(c.fovy.to_radians(), aspect, near, FAR), look_at(eye, target, [0.0, 0.0, 1.0]));
        let mut cols = [0.0f32; 16];
        for i in 0..4 {
            for j in 0..4 {
                cols[4 * j + i] = view_proj[4 * i + j] as f32;
            }
        }
        let l = normalize(LIGHT_DIR);
        let fog_start = (3.0 * self.distance).max(6.0) as f32;
        gpu::Globals {
            view_proj: cols,
            light_dir: [l[0] as f32, l[1] as f32, l[2] as f32, 0.0],
            eye: [eye[0] as f32, eye[1] as f32, eye[2] as f32, 1.0],
            shading: [AMBIENT, DIFFUSE, fog_start, fog_start * 3.0],
            sky: [SKY[0], SKY[1], SKY[2], 1.0],
        }
    }
}

/// Appends `mesh` placed at `pos` with rotation (and scale) `mat`: position,
/// normal, colour, pattern and one float of padding per vertex.
fn push_mesh(verts: &mut Vec<f32>, indices: &mut Vec<u32>, mesh: &Mesh, pos: Vec3, mat: [f64; 9], rgba: [f32; 4], ground: bool) {
    let base = (verts.len() / gpu::VERTEX_FLOATS) as u32;
    for (p, nrm) in mesh.positions.iter().zip(&mesh.normals) {
        let w = add(pos, mat_vec(mat, *p));
        let n = normalize(mat_vec(mat, *nrm));
        verts.extend_from_slice(&[w[0] as f32, w[1] as f32, w[2] as f32, n[0] as f32, n[1] as f32, n[2] as f32]);
        verts.extend_from_slice(&rgba);
        verts.extend_from_slice(&[f32::from(u8::from(ground)), 0.0]);
    }
    indices.extend(mesh.indices.iter().map(|i| base + i));
}

/// Row-major 4x4 product.
fn mat4_mul(a: [f64; 16], b: [f64; 16]) -> [f64; 16] {
    let mut c = [0.0; 16];
    for i in 0..4 {
        for j in 0..4 {
            c[4 * i + j] = (0..4).map(|k| a[4 * i + k] * b[4 * k + j]).sum();
        }
    }
    c
}

/// The view matrix (row-major) of a camera at `eye` looking at `target`.
fn look_at(eye: Vec3, target: Vec3, up: Vec3) -> [f64; 16] {
    let f = normalize(sub(target, eye));
    let s = normalize(cross(f, up));
    let u = cross(s, f);
    [s[0], s[1], s[2], -dot(s, eye), u[0], u[1], u[2], -dot(u, eye), -f[0], -f[1], -f[2], dot(f, eye), 0.0, 0.0, 0.0, 1.0]
}

/// A right-handed perspective projection onto wgpu's depth range [0, 1] (row-major).
fn perspective(fovy: f64, aspect: f64, near: f64, far: f64) -> [f64; 16] {
    let f = 1.0 / (fovy / 2.0).tan();
    let (a, b) = (far / (near - far), near * far / (near - far));
    [f / aspect, 0.0, 0.0, 0.0, 0.0, f, 0.0, 0.0, 0.0, 0.0, a, b, 0.0, 0.0, -1.0, 0.0]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The target projects to the image centre at depth in (0, 1); a point
    /// behind the camera has w < 0.
    #[test]
    fn camera_matrices_project_the_target_to_the_centre() {
        let eye = [3.0, -2.0, 2.0];
        let target = [0.5, 0.2, 0.3];
        let vp = mat4_mul(perspective(45f64.to_radians(), 4.0 / 3.0, 0.05, 100.0), look_at(eye, target, [0.0, 0.0, 1.0]));
        let clip = |p: Vec3| {
            let h = [p[0], p[1], p[2], 1.0];
            let r: Vec<f64> = (0..4).map(|i| (0..4).map(|k| vp[4 * i + k] * h[k]).sum()).collect();
            r
        };
        let c = clip(target);
        assert!((c[0] / c[3]).abs() < 1e-12 && (c[1] / c[3]).abs() < 1e-12);
        assert!(c[2] / c[3] > 0.0 && c[2] / c[3] < 1.0);
        // A point above the target appears above the centre (+y in clip space).
        let up = clip([target[0], target[1], target[2] + 0.1]);
        assert!(up[1] / up[3] > 0.0);
        let behind = clip(add(eye, sub(eye, target)));
        assert!(behind[3] < 0.0);
    }

    #[test]
    fn options_out_of_range_are_errors() {
        let bad = [
            Options { width: 0, ..Options::default() },
            Options { height: MAX_SIZE + 1, ..Options::default() },
            Options { camera: Camera { distance: Some(0.0), ..Camera::default() }, ..Options::default() },
            Options { camera: Camera { elevation: 90.0, ..Camera::default() }, ..Options::default() },
            Options { camera: Camera { fovy: f64::NAN, ..Camera::default() }, ..Options::default() },
        ];
        for o in bad {
            assert!(matches!(o.check(), Err(RenderError::Invalid(_))), "{o:?}");
        }
        assert!(Options::default().check().is_ok());
    }
}
