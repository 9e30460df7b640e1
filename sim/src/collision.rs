//! Collision detection with MuJoCo 4.0.1's results: which geom pairs are
//! checked, the contacts each pair produces (count, position, frame,
//! distance) and the contact parameters.
//!
//! The module works on plain data. A [`CollisionModel`] is built once (from
//! a [`Scene`] or from per-body and per-geom descriptions) and holds a
//! [`CollisionTable`]: the candidate geom pairs that pass MuJoCo's
//! structural filters (same body, parent-child, excluded body pairs,
//! contype/conaffinity, static-static), plus the explicit `<pair>`s. Each
//! step, [`CollisionModel::collide`] takes the global geom poses (MuJoCo's
//! `geom_xpos`, `geom_xmat`), runs the bounding-sphere test and the narrow
//! phase on every candidate, mixes the contact parameters and fills a
//! preallocated [`Contacts`] buffer. A model with fewer than
//! [`BROADPHASE_MIN_CANDIDATES`] candidates stores them and tests them all
//! (list mode); a larger one stores none and finds the pairs to test with a
//! sweep-and-prune each step (broadphase mode), with the same contacts in
//! the same order. Neither allocates in steady state (broadphase mode's
//! scratch in [`Contacts`] grows only when a pass finds more pairs than any
//! before).
//!
//! Supported pairs are those MuJoCo handles with analytic colliders: plane
//! against sphere, capsule, ellipsoid, cylinder and box; sphere against
//! sphere, capsule, cylinder and box; capsule-capsule, capsule-box and
//! box-box. Pairs MuJoCo sends to its general convex collider (anything
//! else with an ellipsoid or a cylinder) are refused when the model is
//! built. See `docs/collision.md` for the algorithms and measured parity.

mod boxbox;
mod capsule_box;
pub mod narrow;

use mxt_math::{add_scaled, col, cross, dot, norm, normalize, sub, Mat3, Vec3};
use mxt_scene::compiled;
use mxt_scene::scene::{GeomType, Scene, SimOptions};
use mxt_scene::{Error, Result};

pub use narrow::{collider, type_rank, Collider, PreContact, PreContacts, MAX_PAIR_CONTACTS};

/// MuJoCo's contact frame from a normal (row 0) and an optional first
/// tangent. Without a tangent the frame takes world y (or world z when the
/// normal is within 60 degrees of y) made orthogonal to the normal; a given
/// tangent is used as it is (colliders pass unit vectors orthogonal to the
/// normal) and the third row is `normal x tangent`.
pub fn make_frame(normal: Vec3, tangent: Option<Vec3>) -> Mat3 {
    let t = match tangent {
        Some(t) => t,
        None => {
            let guess = if normal[1] > -0.5 && normal[1] < 0.5 { [0.0, 1.0, 0.0] } else { [0.0, 0.0, 1.0] };
            normalize(add_scaled(guess, normal, -dot(normal, guess)))
        }
    };
    let b = cross(normal, t);
    [normal[0], normal[1], normal[2], t[0], t[1], t[2], b[0], b[1], b[2]]
}

/// A geom's type and size (MuJoCo's meaning per type: radius, half-length,
/// half-sizes).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GeomShape {
    pub kind: GeomType,
    pub size: [f64; 3],
}

impl GeomShape {
    /// Radius of the bounding sphere about the geom centre (`geom_rbound`);
    /// 0 for planes, which are tested by their normal distance instead.
    pub fn rbound(&self) -> f64 {
        let s = self.size;
        match self.kind {
            GeomType::Plane => 0.0,
            GeomType::Sphere => s[0],
            GeomType::Capsule => s[0] + s[1],
            GeomType::Ellipsoid => s[0].max(s[1]).max(s[2]),
            GeomType::Cylinder => (s[0] * s[0] + s[1] * s[1]).sqrt(),
            GeomType::Box => (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt(),
        }
    }
}

/// A geom's global pose: position and row-major orientation matrix, as
/// `geom_xpos` and `geom_xmat`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GeomPose {
    pub pos: [f64; 3],
    pub mat: [f64; 9],
}

/// A geom's contact attributes, as in MJCF (`friction` has MuJoCo's three
/// geom coefficients: sliding, torsional, rolling).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GeomContact {
    pub contype: u32,
    pub conaffinity: u32,
    pub condim: u32,
    pub priority: i32,
    pub friction: [f64; 3],
    pub solmix: f64,
    pub solref: [f64; 2],
    pub solimp: [f64; 5],
    pub margin: f64,
    pub gap: f64,
}

/// One geom as the collider sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CollisionGeom {
    pub shape: GeomShape,
    /// Index of the body the geom belongs to.
    pub body: usize,
    pub contact: GeomContact,
}

/// The parameters of a contact (or of an explicit pair, which sets them all).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairParams {
    pub condim: u32,
    pub friction: [f64; 5],
    pub solref: [f64; 2],
    pub solreffriction: [f64; 2],
    pub solimp: [f64; 5],
    /// Distance below which the contact makes force (`includemargin`).
    pub margin: f64,
    /// Extra detection distance beyond `margin`: contacts with
    /// `margin < dist <= margin + gap` are reported but make no force.
    pub gap: f64,
}

/// An explicit `<contact><pair>`: it bypasses the filters and brings its
/// own parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExplicitPair {
    pub geom: [usize; 2],
    pub params: PairParams,
}

/// What the filters need to know about a body.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CollisionBody {
    /// Parent body index (the world, body 0, is its own parent).
    pub parent: usize,
    /// The body has joints (degrees of freedom of its own).
    pub has_joints: bool,
    /// A mocap body: it heads its own weld group, with no degrees of freedom.
    pub mocap: bool,
}

/// `<option>` settings the per-step collision reads.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CollisionOptions {
    /// The `contact` flag; off means no contacts at all.
    pub contact: bool,
    /// The `override` flag with `o_margin`, `o_solref`, `o_solimp`,
    /// `o_friction`.
    pub override_: Option<ContactOverride>,
}

impl Default for CollisionOptions {
    fn default() -> Self {
        Self { contact: true, override_: None }
    }
}

impl CollisionOptions {
    /// The options of a scene.
    pub fn from_options(o: &SimOptions) -> Self {
        let override_ = o.flags.override_.then_some(ContactOverride {
            margin: o.o_margin,
            solref: o.o_solref,
            solimp: o.o_solimp,
            friction: o.o_friction,
        });
        Self { contact: o.flags.contact && o.flags.constraint, override_ }
    }
}

/// Contact parameters that replace every contact's (and pair's) when the
/// `override` flag is on; the detection distance is then `margin` plus the
/// pair's gap (MuJoCo 4.0.1 keeps the gap).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactOverride {
    pub margin: f64,
    pub solref: [f64; 2],
    pub solimp: [f64; 5],
    pub friction: [f64; 5],
}

/// One contact, with MuJoCo's field names (`mjContact`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact {
    /// Signed distance between the surfaces; negative is penetration.
    pub dist: f64,
    /// Midpoint between the surfaces.
    pub pos: [f64; 3],
    /// Contact frame, rows: normal (from `geom[0]` to `geom[1]`), tangents.
    pub frame: [f64; 9],
    /// Distance below which the contact makes force (the pair's margin).
    pub includemargin: f64,
    /// Sliding (2), torsional, rolling (2).
    pub friction: [f64; 5],
    pub solref: [f64; 2],
    pub solreffriction: [f64; 2],
    pub solimp: [f64; 5],
    /// Friction of the regularized cone; set by the constraint stage, 0 here.
    pub mu: f64,
    /// Contact dimensionality (the pair's condim: 1, 3, 4 or 6).
    pub dim: u32,
    /// Geom ids, in MuJoCo's order (lower type rank first).
    pub geom: [usize; 2],
    /// 1 when the contact lies in the gap (`dist > includemargin`) and makes
    /// no force, else 0 (the constraint stage may set MuJoCo's other codes).
    pub exclude: i32,
    /// First constraint row of this contact (`efc_address`), set by the
    /// constraint stage; `usize::MAX` while the contact has no rows.
    pub efc_address: usize,
}

/// A fixed-capacity contact list. Filling it never allocates; contacts
/// beyond the capacity are counted, never silently lost. It also keeps the
/// scratch of a broadphase-mode pass ([`CollisionMode::Broadphase`]: the
/// geoms' sweep boxes and the pairs found), which grows at the first such
/// pass and when a pass finds more pairs than any before, and is reused
/// otherwise.
#[derive(Clone, Debug)]
pub struct Contacts {
    list: Vec<Contact>,
    capacity: usize,
    dropped: usize,
    scratch: BroadphaseScratch,
}

impl Contacts {
    /// An empty list that holds up to `capacity` contacts.
    pub fn with_capacity(capacity: usize) -> Self {
        Self { list: Vec::with_capacity(capacity), capacity, dropped: 0, scratch: BroadphaseScratch::default() }
    }

    /// The contacts of the last [`CollisionModel::collide`].
    pub fn as_slice(&self) -> &[Contact] {
        &self.list
    }

    /// The contacts, writable (the constraint stage sets `mu` and `efc_address`).
    pub fn as_mut_slice(&mut self) -> &mut [Contact] {
        &mut self.list
    }

    /// Number of contacts held (`ncon`).
    pub fn len(&self) -> usize {
        self.list.len()
    }

    /// Whether no contact is held.
    pub fn is_empty(&self) -> bool {
        self.list.is_empty()
    }

    /// Most contacts the list holds.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Contacts found by the last collision that did not fit.
    pub fn dropped(&self) -> usize {
        self.dropped
    }

    /// Replaces the list with `contacts` (those beyond the capacity are
    /// counted as dropped), e.g. to solve rows taken from another simulator.
    pub fn set_from(&mut self, contacts: &[Contact]) {
        self.clear();
        for c in contacts {
            self.push(*c);
        }
    }

    fn clear(&mut self) {
        self.list.clear();
        self.dropped = 0;
    }

    fn push(&mut self, c: Contact) {
        if self.list.len() < self.capacity {
            self.list.push(c);
        } else {
            self.dropped += 1;
        }
    }
}

/// Why a collision pass failed.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum CollisionError {
    /// More contacts than the buffer holds; the first `capacity` are kept.
    #[error("contact buffer overflow: {found} contacts found, capacity {capacity}")]
    Overflow { found: usize, capacity: usize },
    /// Pose arrays of the wrong length.
    #[error("geom poses: expected {expected} numbers in {what}, got {got}")]
    PoseLength { what: &'static str, expected: usize, got: usize },
}

/// A geom pair checked every step, in collider order (lower type rank
/// first), with the explicit pair it comes from, if any.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Candidate {
    pub geom: [usize; 2],
    pub pair: Option<usize>,
}

/// Read access to what the per-step collision needs about geoms and
/// explicit pairs. [`crate::Model`] implements it on its MuJoCo-named
/// `geom_*` and `pair_*` arrays (so edits to them take effect at the next
/// step); [`CollisionModel`] on its plain-data geoms, for tests and tools.
/// Both run the same code ([`CollisionTable::collide`]).
pub trait CollisionGeoms {
    /// Number of geoms.
    fn ngeom(&self) -> usize;
    /// Type and size of geom `g`.
    fn shape(&self, g: usize) -> GeomShape;
    /// Bounding-sphere radius of geom `g` (`geom_rbound`).
    fn rbound(&self, g: usize) -> f64;
    /// Body of geom `g` (`geom_bodyid`).
    fn body(&self, g: usize) -> usize;
    /// Contact attributes of geom `g`.
    fn contact(&self, g: usize) -> GeomContact;
    /// Parameters of explicit pair `p`.
    fn pair_params(&self, p: usize) -> PairParams;
}

/// The static part of collision detection on plain data: geoms, explicit
/// pairs and the candidate pairs fixed at build time. Geom contact
/// attributes and pair parameters may be edited between steps. (A
/// [`crate::Model`] does not use this type: it keeps its geoms in its own
/// arrays and only a [`CollisionTable`].)
#[derive(Clone, Debug)]
pub struct CollisionModel {
    pub geoms: Vec<CollisionGeom>,
    pub pairs: Vec<ExplicitPair>,
    /// Per body: the root of its weld group (`body_weldid`).
    pub body_weldid: Vec<usize>,
    table: CollisionTable,
}

impl CollisionGeoms for CollisionModel {
    fn ngeom(&self) -> usize {
        self.geoms.len()
    }
    fn shape(&self, g: usize) -> GeomShape {
        self.geoms[g].shape
    }
    fn rbound(&self, g: usize) -> f64 {
        self.geoms[g].shape.rbound()
    }
    fn body(&self, g: usize) -> usize {
        self.geoms[g].body
    }
    fn contact(&self, g: usize) -> GeomContact {
        self.geoms[g].contact
    }
    fn pair_params(&self, p: usize) -> PairParams {
        self.pairs[p].params
    }
}

/// Most contacts MuJoCo's collider for this type pair can produce.
pub fn max_pair_contacts(a: GeomType, b: GeomType) -> usize {
    use GeomType::*;
    let (a, b) = if type_rank(a) <= type_rank(b) { (a, b) } else { (b, a) };
    match (a, b) {
        (Plane, Capsule) | (Capsule, Capsule) | (Capsule, Box) => 2,
        (Plane, Cylinder) | (Plane, Box) => 4,
        (Box, Box) => MAX_PAIR_CONTACTS,
        _ => 1,
    }
}

fn ordered(kind: &dyn Fn(usize) -> GeomType, a: usize, b: usize) -> [usize; 2] {
    if type_rank(kind(a)) <= type_rank(kind(b)) {
        [a, b]
    } else {
        [b, a]
    }
}

/// Static candidate pairs from which [`CollisionTable::build`] chooses
/// broadphase mode (64 Ki, 2 MiB of stored list). Below it the table keeps
/// the candidate list and tests every pair every step (list mode: every
/// catalogue model, the largest of which has 71 candidates, and every test
/// model but the large ones built for this); from it on the list is not
/// stored and each step finds the pairs with a sweep-and-prune instead
/// (broadphase mode; 3000 free boxes on a plane have 4.5 M candidates).
/// Both modes give the same contacts in the same order; see
/// [`CollisionMode`] and `docs/collision.md`.
pub const BROADPHASE_MIN_CANDIDATES: usize = 1 << 16;

/// How a [`CollisionTable`] finds the geom pairs to test each step. The
/// contacts (values and order) do not depend on it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum CollisionMode {
    /// The candidate pairs are stored when the table is built and every one
    /// is tested every step (models with fewer than
    /// [`BROADPHASE_MIN_CANDIDATES`] candidates).
    #[default]
    List,
    /// The candidates are only counted when the table is built; each step
    /// a sweep-and-prune over the geoms' bounding boxes proposes the pairs
    /// that may touch, which the static filters then check, and the
    /// survivors are tested in list mode's order.
    Broadphase,
}

/// The bodies as the structural filters see them.
#[derive(Clone, Copy, Debug)]
pub struct TableBodies<'a> {
    /// `body_parentid` (the world, body 0, is its own parent).
    pub parentid: &'a [usize],
    /// `body_weldid`: the root of each body's weld group.
    pub weldid: &'a [usize],
    /// Per body: whether its weld group moves (its root has joints).
    pub movable: &'a [bool],
}

/// Per geom, what the static filters read, fixed when the table is built.
#[derive(Clone, Copy, Debug, PartialEq)]
struct FilterGeom {
    body: usize,
    /// Weld group of the body.
    weld: usize,
    /// Weld group of the parent of the body's weld root.
    weldparent: usize,
    movable: bool,
    contype: u32,
    conaffinity: u32,
    kind: GeomType,
}

/// What the static filters decide about a geom pair.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Verdict {
    /// Not a dynamic candidate.
    Skip,
    /// A candidate with an analytic collider.
    Keep,
    /// It passes the filters but needs the general convex collider.
    Convex,
}

/// MuJoCo's static pair filters on build-time data: one piece of code for
/// the enumeration at build time and the broadphase's checks each step.
#[derive(Clone, Debug, Default, PartialEq)]
struct Filters {
    geoms: Vec<FilterGeom>,
    /// Excluded body pairs as (lower, higher), sorted.
    excludes: Vec<(usize, usize)>,
    /// Geom pairs of the explicit pairs as (lower, higher), sorted.
    explicit: Vec<(usize, usize)>,
    filterparent: bool,
}

impl Filters {
    /// The verdict on geoms `a < b` (the dynamic pair filters of list
    /// mode's enumeration, in that order; explicit pairs are skipped since
    /// they are candidates of their own).
    #[inline]
    fn verdict(&self, a: usize, b: usize) -> Verdict {
        let (ga, gb) = (&self.geoms[a], &self.geoms[b]);
        if ga.weld == gb.weld || (!ga.movable && !gb.movable) {
            return Verdict::Skip;
        }
        if self.filterparent && ((ga.weld != 0 && gb.weldparent == ga.weld) || (gb.weld != 0 && ga.weldparent == gb.weld)) {
            return Verdict::Skip;
        }
        if ga.contype & gb.conaffinity == 0 && gb.contype & ga.conaffinity == 0 {
            return Verdict::Skip;
        }
        if !self.excludes.is_empty() && self.excludes.binary_search(&(ga.body.min(gb.body), ga.body.max(gb.body))).is_ok() {
            return Verdict::Skip;
        }
        if !self.explicit.is_empty() && self.explicit.binary_search(&(a, b)).is_ok() {
            return Verdict::Skip;
        }
        match collider(ga.kind, gb.kind) {
            Collider::Analytic => Verdict::Keep,
            Collider::None => Verdict::Skip,
            Collider::Convex => Verdict::Convex,
        }
    }

    /// The candidate of geoms `a < b`, in collider order.
    #[inline]
    fn candidate(&self, a: usize, b: usize) -> Candidate {
        let geom = if type_rank(self.geoms[a].kind) <= type_rank(self.geoms[b].kind) { [a, b] } else { [b, a] };
        Candidate { geom, pair: None }
    }

    /// Visits every dynamic candidate in list mode's order ((a, b)
    /// ascending), O(ngeom^2).
    fn for_each_dynamic(&self, mut f: impl FnMut(usize, usize, Verdict)) {
        let n = self.geoms.len();
        for a in 0..n {
            for b in a + 1..n {
                let v = self.verdict(a, b);
                if v != Verdict::Skip {
                    f(a, b, v);
                }
            }
        }
    }
}

/// What broadphase mode keeps instead of the candidate list.
#[derive(Clone, Debug, Default, PartialEq)]
struct Broadphase {
    filters: Filters,
    /// The explicit pairs' candidates, in pair order (tested every step).
    explicit: Vec<Candidate>,
    /// The candidates with a plane, in list order: planes are infinite
    /// (`geom_rbound` 0) and static, so these are tested every step.
    plane_pairs: Vec<Candidate>,
    /// The non-plane geoms in at least one non-plane candidate, ascending:
    /// the geoms the sweep sorts.
    sweep: Vec<u32>,
}

/// A geom's axis-aligned box in the sweep.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct SweepBox {
    lo: [f64; 3],
    hi: [f64; 3],
    geom: u32,
}

/// Scratch of a broadphase-mode collision pass, kept in [`Contacts`] so
/// that steps do not allocate: the geoms' boxes in sweep order, the geoms
/// whose box is not finite, and the emitted pairs. Its vectors grow at the
/// first pass and whenever a pass emits more pairs than any before, and
/// are reused otherwise (list mode leaves them empty).
#[derive(Clone, Debug, Default)]
struct BroadphaseScratch {
    boxes: Vec<SweepBox>,
    /// Geoms whose box would be unbounded or so large that a bounding
    /// sum might overflow: paired with every sweep geom.
    huge: Vec<u32>,
    /// Emitted candidates, `(a << 32) | b` with `a < b`.
    pairs: Vec<u64>,
}

/// A geom whose radius, margin and gap add up (in magnitude) to more than
/// this gets no sweep box and is paired with every sweep geom, so that no
/// bounding sum can overflow to infinity unseen.
const HUGE_EXTENT: f64 = 1e300;

/// Slack added to each sweep box's half-side, relative to the magnitudes
/// the bounding-sphere test adds and subtracts (radius, margin, gap,
/// coordinates): far above its rounding, so the boxes stay conservative.
const BOX_SLACK: f64 = 1e-9;

/// Most geoms a table takes (the broadphase packs two geom ids in 64 bits).
pub const MAX_GEOMS: usize = u32::MAX as usize;

/// The structural part of collision detection, derived once from the
/// geoms, bodies, excludes and explicit pairs: the candidate pairs that
/// pass MuJoCo's static filters (stored in [`CollisionMode::List`], only
/// counted in [`CollisionMode::Broadphase`]), the most contacts they can
/// produce and the pairs left out for want of a collider. It holds no geom
/// attributes beyond what the filters read: the per-step pass reads those
/// from a [`CollisionGeoms`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CollisionTable {
    /// List mode: every candidate. Broadphase mode: empty.
    candidates: Vec<Candidate>,
    /// Broadphase mode's filters and fixed pairs (`None` in list mode).
    broadphase: Option<Box<Broadphase>>,
    ncandidates: usize,
    max_contacts: usize,
    unsupported: Vec<[usize; 2]>,
}

impl CollisionTable {
    /// Builds the table from the geoms of `geoms`, the bodies, the
    /// excluded body pairs and the explicit geom pairs (whose parameters
    /// `geoms` gives by index). `filterparent` is the option flag (fixed
    /// here, as the candidate structure is; so are the geoms' types, bodies
    /// and contype/conaffinity). With `refuse_convex`, a dynamic candidate
    /// that needs MuJoCo's general convex collider is an error naming the
    /// geoms (skipping it would change the physics); otherwise it is left
    /// out and listed in [`CollisionTable::unsupported`]. The mode is list
    /// mode below [`BROADPHASE_MIN_CANDIDATES`] candidates, else
    /// broadphase mode.
    #[allow(clippy::too_many_arguments)]
    pub fn build(
        geoms: &dyn CollisionGeoms,
        bodies: TableBodies,
        excludes: &[[usize; 2]],
        pairs: &[[usize; 2]],
        filterparent: bool,
        refuse_convex: bool,
        geom_name: &dyn Fn(usize) -> String,
    ) -> Result<Self> {
        Self::build_with_threshold(geoms, bodies, excludes, pairs, filterparent, refuse_convex, geom_name, BROADPHASE_MIN_CANDIDATES)
    }

    /// As [`CollisionTable::build`], with broadphase mode from
    /// `broadphase_min` candidates on (0: always, `usize::MAX`: never), for
    /// tests comparing the two modes.
    #[doc(hidden)]
    #[allow(clippy::too_many_arguments)]
    pub fn build_with_threshold(
        geoms: &dyn CollisionGeoms,
        bodies: TableBodies,
        excludes: &[[usize; 2]],
        pairs: &[[usize; 2]],
        filterparent: bool,
        refuse_convex: bool,
        geom_name: &dyn Fn(usize) -> String,
        broadphase_min: usize,
    ) -> Result<Self> {
        let nbody = bodies.parentid.len();
        let ngeom = geoms.ngeom();
        let weld = bodies.weldid;
        let movable = |b: usize| bodies.movable[b];
        let kind = |g: usize| geoms.shape(g).kind;
        if ngeom > MAX_GEOMS {
            return Err(Error::invalid("collision model", format!("{ngeom} geoms, more than collision::MAX_GEOMS ({MAX_GEOMS})")));
        }
        for g in 0..ngeom {
            let body = geoms.body(g);
            if body >= nbody {
                return Err(Error::invalid(format!("collision model: geom {}", geom_name(g)), format!("body {body} out of range")));
            }
            if kind(g) == GeomType::Plane && movable(body) {
                return Err(Error::invalid(format!("collision model: geom {}", geom_name(g)), "a plane must be in a static body"));
            }
        }
        for e in excludes {
            if e[0] >= nbody || e[1] >= nbody {
                return Err(Error::invalid("collision model: exclude", format!("body pair {e:?} out of range")));
            }
        }
        let mut explicit = Vec::with_capacity(pairs.len());
        for (p, pair) in pairs.iter().enumerate() {
            let [a, b] = *pair;
            if a >= ngeom || b >= ngeom || a == b {
                return Err(Error::invalid(format!("collision model: pair #{p}"), format!("bad geom pair {pair:?}")));
            }
            let (ka, kb) = (kind(a), kind(b));
            match collider(ka, kb) {
                Collider::Analytic => {}
                Collider::None => {
                    return Err(Error::invalid(
                        format!("collision model: pair {} - {}", geom_name(a), geom_name(b)),
                        "MuJoCo has no collider for two planes",
                    ))
                }
                Collider::Convex => return Err(unsupported(geom_name(a), geom_name(b), ka, kb)),
            }
            explicit.push((a.min(b), a.max(b)));
        }
        explicit.sort_unstable();
        explicit.dedup();
        let mut ex: Vec<(usize, usize)> = excludes.iter().map(|e| (e[0].min(e[1]), e[0].max(e[1]))).collect();
        ex.sort_unstable();
        ex.dedup();
        let filters = Filters {
            geoms: (0..ngeom)
                .map(|g| {
                    let body = geoms.body(g);
                    let c = geoms.contact(g);
                    FilterGeom {
                        body,
                        weld: weld[body],
                        weldparent: weld[bodies.parentid[weld[body]]],
                        movable: movable(body),
                        contype: c.contype,
                        conaffinity: c.conaffinity,
                        kind: kind(g),
                    }
                })
                .collect(),
            excludes: ex,
            explicit,
            filterparent,
        };

        let explicit_cands: Vec<Candidate> = pairs
            .iter()
            .enumerate()
            .map(|(p, pair)| Candidate { geom: ordered(&kind, pair[0].min(pair[1]), pair[0].max(pair[1])), pair: Some(p) })
            .collect();
        let fkind = |g: usize| filters.geoms[g].kind;
        let contacts_of = |c: &Candidate| max_pair_contacts(fkind(c.geom[0]), fkind(c.geom[1]));
        let mut ncandidates = explicit_cands.len();
        let mut max_contacts = explicit_cands.iter().map(contacts_of).fold(0usize, usize::saturating_add);
        // The list is stored while it stays below the threshold, dropped once
        // it reaches it; counting goes on either way.
        let mut list = (ncandidates < broadphase_min).then(|| explicit_cands.clone());
        let mut plane_pairs = Vec::new();
        let mut in_sweep = vec![false; ngeom];
        let mut skipped = Vec::new();
        let mut refused = None;
        filters.for_each_dynamic(|a, b, v| {
            if refused.is_some() {
                return;
            }
            let cand = filters.candidate(a, b);
            match v {
                Verdict::Keep => {
                    ncandidates += 1;
                    max_contacts = max_contacts.saturating_add(contacts_of(&cand));
                    if let Some(l) = &mut list {
                        if ncandidates >= broadphase_min {
                            list = None;
                        } else {
                            l.push(cand);
                        }
                    }
                    if fkind(a) == GeomType::Plane || fkind(b) == GeomType::Plane {
                        plane_pairs.push(cand);
                    } else {
                        in_sweep[a] = true;
                        in_sweep[b] = true;
                    }
                }
                Verdict::Convex if refuse_convex => refused = Some((a, b)),
                Verdict::Convex => skipped.push(cand.geom),
                Verdict::Skip => {}
            }
        });
        if let Some((a, b)) = refused {
            return Err(unsupported(geom_name(a), geom_name(b), kind(a), kind(b)));
        }
        Ok(match list {
            Some(candidates) => Self { candidates, broadphase: None, ncandidates, max_contacts, unsupported: skipped },
            None => {
                let sweep = (0..ngeom).filter(|&g| in_sweep[g]).map(|g| g as u32).collect();
                let bp = Broadphase { filters, explicit: explicit_cands, plane_pairs, sweep };
                Self { candidates: Vec::new(), broadphase: Some(Box::new(bp)), ncandidates, max_contacts, unsupported: skipped }
            }
        })
    }

    /// How the table finds the pairs to test each step.
    pub fn mode(&self) -> CollisionMode {
        if self.broadphase.is_some() {
            CollisionMode::Broadphase
        } else {
            CollisionMode::List
        }
    }

    /// The stored candidate pairs, explicit pairs first, then the others in
    /// geom order; empty in broadphase mode, which stores none (see
    /// [`CollisionTable::for_each_candidate`] and
    /// [`CollisionTable::ncandidates`]).
    pub fn candidates(&self) -> &[Candidate] {
        &self.candidates
    }

    /// Number of candidate pairs (explicit pairs included), in either mode.
    pub fn ncandidates(&self) -> usize {
        self.ncandidates
    }

    /// Visits every candidate pair in list order (explicit pairs first,
    /// then the others by geom ids): the stored list in list mode, a fresh
    /// O(ngeom^2) enumeration of the build-time filters in broadphase mode
    /// (for build-time work such as sizing, not for a step).
    pub fn for_each_candidate(&self, mut f: impl FnMut(&Candidate)) {
        match &self.broadphase {
            None => self.candidates.iter().for_each(f),
            Some(bp) => {
                bp.explicit.iter().for_each(&mut f);
                bp.filters.for_each_dynamic(|a, b, v| {
                    if v == Verdict::Keep {
                        f(&bp.filters.candidate(a, b));
                    }
                });
            }
        }
    }

    /// An upper bound on the contacts one step can produce (the sum of the
    /// candidates' most contacts, saturating); a [`Contacts`] of this
    /// capacity never overflows.
    pub fn max_contacts(&self) -> usize {
        self.max_contacts
    }

    /// Geom pairs left out because they need the general convex collider
    /// (only when built without `refuse_convex`).
    pub fn unsupported(&self) -> &[[usize; 2]] {
        &self.unsupported
    }

    /// The parameters of candidate `cand` as the step uses them: the
    /// explicit pair's, else the two geoms' attributes mixed as MuJoCo does
    /// (before the `override` option).
    #[inline]
    pub fn params<G: CollisionGeoms + ?Sized>(geoms: &G, cand: &Candidate) -> PairParams {
        match cand.pair {
            Some(p) => geoms.pair_params(p),
            None => mix(&geoms.contact(cand.geom[0]), &geoms.contact(cand.geom[1])),
        }
    }

    /// One collision pass: fills `out` with the contacts of every candidate
    /// pair at the given global geom poses (`geom_xpos`: 3 per geom,
    /// `geom_xmat`: 9 per geom, row-major), reading shapes, bounding radii,
    /// attributes and pair parameters from `geoms`. In list mode every
    /// stored candidate is tested; in broadphase mode a sweep-and-prune
    /// proposes the pairs, which are tested in the same order, so the
    /// contacts are the same in both. Returns the contact count, or an
    /// overflow error (the buffer then holds the first `capacity` contacts
    /// and [`Contacts::dropped`] tells how many did not fit).
    pub fn collide<G: CollisionGeoms + ?Sized>(
        &self,
        geoms: &G,
        geom_xpos: &[f64],
        geom_xmat: &[f64],
        opt: &CollisionOptions,
        out: &mut Contacts,
    ) -> std::result::Result<usize, CollisionError> {
        out.clear();
        let n = geoms.ngeom();
        if geom_xpos.len() != 3 * n {
            return Err(CollisionError::PoseLength { what: "geom_xpos", expected: 3 * n, got: geom_xpos.len() });
        }
        if geom_xmat.len() != 9 * n {
            return Err(CollisionError::PoseLength { what: "geom_xmat", expected: 9 * n, got: geom_xmat.len() });
        }
        if !opt.contact {
            return Ok(0);
        }
        let mut pre = PreContacts::new();
        match &self.broadphase {
            None => {
                for cand in &self.candidates {
                    collide_candidate(geoms, cand, geom_xpos, geom_xmat, opt, &mut pre, out);
                }
            }
            Some(bp) => {
                let mut scratch = std::mem::take(&mut out.scratch);
                bp.sweep_pairs(geoms, geom_xpos, opt, &mut scratch);
                for cand in &bp.explicit {
                    collide_candidate(geoms, cand, geom_xpos, geom_xmat, opt, &mut pre, out);
                }
                // Plane pairs and swept pairs, merged in (a, b) order.
                let key = |c: &Candidate| ((c.geom[0].min(c.geom[1]) as u64) << 32) | c.geom[0].max(c.geom[1]) as u64;
                let (planes, swept) = (&bp.plane_pairs, &scratch.pairs);
                let (mut i, mut j) = (0, 0);
                while i < planes.len() || j < swept.len() {
                    let cand = if j == swept.len() || (i < planes.len() && key(&planes[i]) < swept[j]) {
                        i += 1;
                        planes[i - 1]
                    } else {
                        j += 1;
                        bp.filters.candidate((swept[j - 1] >> 32) as usize, (swept[j - 1] & 0xffff_ffff) as usize)
                    };
                    collide_candidate(geoms, &cand, geom_xpos, geom_xmat, opt, &mut pre, out);
                }
                out.scratch = scratch;
            }
        }
        if out.dropped > 0 {
            return Err(CollisionError::Overflow { found: out.list.len() + out.dropped, capacity: out.capacity });
        }
        Ok(out.len())
    }
}

impl Broadphase {
    /// Fills `scratch.pairs` with the non-plane candidates whose inflated
    /// bounding boxes overlap, sorted by (a, b): a superset of those whose
    /// bounding spheres pass [`bounding_overlap`] this step.
    ///
    /// Each sweep geom's box is the cube about `geom_xpos` of half-side
    /// `rbound + margin + gap` (with `override`: `rbound + o_margin / 2 +
    /// gap`), so that two half-sides add up to the pair's bounding sum, plus
    /// a relative slack far above rounding. The boxes are sorted by their
    /// low end along the axis where the centres spread most (ties by geom
    /// id) and swept; a pair whose boxes also overlap on the other two axes
    /// goes through the static filters. A geom with a NaN (position,
    /// radius, margin, gap) cannot pass the bounding test and is left out,
    /// as is one at an infinite position unless the other geom is huge; a
    /// huge geom (terms above `HUGE_EXTENT`, or a box that is not finite)
    /// is paired with every other sweep geom.
    fn sweep_pairs<G: CollisionGeoms + ?Sized>(
        &self,
        geoms: &G,
        geom_xpos: &[f64],
        opt: &CollisionOptions,
        scratch: &mut BroadphaseScratch,
    ) {
        scratch.boxes.clear();
        scratch.huge.clear();
        scratch.pairs.clear();
        let (mut sum, mut sumsq) = ([0.0f64; 3], [0.0f64; 3]);
        for &g in &self.sweep {
            let gi = g as usize;
            let p = [geom_xpos[3 * gi], geom_xpos[3 * gi + 1], geom_xpos[3 * gi + 2]];
            let c = geoms.contact(gi);
            let r = geoms.rbound(gi);
            // The half-side before slack, and the size of the terms the
            // bounding test adds for this geom.
            let (half, size) = match &opt.override_ {
                Some(o) => (r + 0.5 * o.margin + c.gap, r.abs() + o.margin.abs() + c.gap.abs()),
                None => (r + c.margin + c.gap, r.abs() + c.margin.abs() + c.gap.abs()),
            };
            if size.is_nan() || p.iter().any(|x| x.is_nan()) {
                // A NaN radius, margin, gap or position fails every bounding
                // test it is in.
                continue;
            }
            if size > HUGE_EXTENT {
                scratch.huge.push(g);
                continue;
            }
            if p.iter().any(|x| x.is_infinite()) {
                // With both geoms' terms below HUGE_EXTENT the bounding sum is
                // finite, so an infinite distance fails it: only a huge geom
                // (paired with every sweep geom below) can meet this one.
                continue;
            }
            let far = p[0].abs().max(p[1].abs()).max(p[2].abs());
            let e = half.max(0.0) + BOX_SLACK * (size + far);
            let b = SweepBox { lo: [p[0] - e, p[1] - e, p[2] - e], hi: [p[0] + e, p[1] + e, p[2] + e], geom: g };
            if b.lo.iter().chain(&b.hi).any(|x| !x.is_finite()) {
                // Near the largest f64: no box, paired with every sweep geom.
                scratch.huge.push(g);
                continue;
            }
            for k in 0..3 {
                sum[k] += p[k];
                sumsq[k] += p[k] * p[k];
            }
            scratch.boxes.push(b);
        }
        let nb = scratch.boxes.len() as f64;
        let mut axis = 0;
        let var = |k: usize| sumsq[k] - sum[k] * sum[k] / nb.max(1.0);
        for k in 1..3 {
            if var(k) > var(axis) {
                axis = k;
            }
        }
        let (o1, o2) = ((axis + 1) % 3, (axis + 2) % 3);
        scratch.boxes.sort_unstable_by(|a, b| a.lo[axis].total_cmp(&b.lo[axis]).then(a.geom.cmp(&b.geom)));
        let boxes = &scratch.boxes;
        for (i, bi) in boxes.iter().enumerate() {
            for bj in &boxes[i + 1..] {
                if bj.lo[axis] > bi.hi[axis] {
                    break;
                }
                if bj.lo[o1] > bi.hi[o1] || bi.lo[o1] > bj.hi[o1] || bj.lo[o2] > bi.hi[o2] || bi.lo[o2] > bj.hi[o2] {
                    continue;
                }
                let (a, b) = (bi.geom.min(bj.geom), bi.geom.max(bj.geom));
                if self.filters.verdict(a as usize, b as usize) == Verdict::Keep {
                    scratch.pairs.push(((a as u64) << 32) | b as u64);
                }
            }
        }
        // Huge geoms against every other sweep geom (each huge-huge pair once).
        for &h in &scratch.huge {
            for &g in &self.sweep {
                if g == h || (g < h && scratch.huge.binary_search(&g).is_ok()) {
                    continue;
                }
                let (a, b) = (h.min(g), h.max(g));
                if self.filters.verdict(a as usize, b as usize) == Verdict::Keep {
                    scratch.pairs.push(((a as u64) << 32) | b as u64);
                }
            }
        }
        scratch.pairs.sort_unstable();
    }
}

/// The per-pair part of a collision pass, the same in both modes: the
/// pair's parameters (explicit, or mixed from the geoms), the `override`
/// option, the bounding-sphere test and the narrow phase, whose contacts are
/// appended to `out`.
#[inline]
fn collide_candidate<G: CollisionGeoms + ?Sized>(
    geoms: &G,
    cand: &Candidate,
    geom_xpos: &[f64],
    geom_xmat: &[f64],
    opt: &CollisionOptions,
    pre: &mut PreContacts,
    out: &mut Contacts,
) {
    let pose = |g: usize| {
        let mut p = GeomPose { pos: [0.0; 3], mat: [0.0; 9] };
        p.pos.copy_from_slice(&geom_xpos[3 * g..3 * g + 3]);
        p.mat.copy_from_slice(&geom_xmat[9 * g..9 * g + 9]);
        p
    };
    let [a, b] = cand.geom;
    let mut params = match cand.pair {
        Some(p) => geoms.pair_params(p),
        None => mix(&geoms.contact(a), &geoms.contact(b)),
    };
    if let Some(o) = &opt.override_ {
        params.margin = o.margin;
        params.friction = o.friction;
        params.solref = o.solref;
        params.solreffriction = o.solref;
        params.solimp = o.solimp;
    }
    let detect = params.margin + params.gap;
    let (sa, sb) = (geoms.shape(a), geoms.shape(b));
    let (pa, pb) = (pose(a), pose(b));
    if !bounding_overlap(sa.kind, geoms.rbound(a), &pa, geoms.rbound(b), &pb, detect) {
        return;
    }
    pre.clear();
    narrow::collide(&sa, &pa, &sb, &pb, detect, pre);
    for c in pre.as_slice() {
        out.push(Contact {
            dist: c.dist,
            pos: c.pos,
            frame: make_frame(c.normal, c.tangent),
            includemargin: params.margin,
            friction: params.friction,
            solref: params.solref,
            solreffriction: params.solreffriction,
            solimp: params.solimp,
            mu: 0.0,
            dim: params.condim,
            geom: [a, b],
            exclude: if c.dist > params.margin { 1 } else { 0 },
            efc_address: usize::MAX,
        });
    }
}

impl CollisionModel {
    /// Builds the collision table (see [`CollisionTable::build`]).
    ///
    /// `bodies` are in MuJoCo's order (parents first, the world at 0);
    /// `excludes` are body pairs; `filterparent` is the option flag (fixed
    /// here, as the candidate structure is). A dynamic candidate must have
    /// an analytic collider; a pair MuJoCo would hand to its general convex
    /// collider is an error naming the geoms, since skipping it would
    /// change the physics.
    pub fn new(
        bodies: &[CollisionBody],
        geoms: Vec<CollisionGeom>,
        excludes: &[[usize; 2]],
        pairs: Vec<ExplicitPair>,
        filterparent: bool,
        geom_name: &dyn Fn(usize) -> String,
    ) -> Result<Self> {
        Self::build(bodies, geoms, excludes, pairs, filterparent, true, geom_name, BROADPHASE_MIN_CANDIDATES)
    }

    /// As [`CollisionModel::new`], with broadphase mode from
    /// `broadphase_min` candidates on (0: always, `usize::MAX`: never), for
    /// tests comparing the two modes.
    #[doc(hidden)]
    pub fn with_broadphase_threshold(
        bodies: &[CollisionBody],
        geoms: Vec<CollisionGeom>,
        excludes: &[[usize; 2]],
        pairs: Vec<ExplicitPair>,
        filterparent: bool,
        geom_name: &dyn Fn(usize) -> String,
        broadphase_min: usize,
    ) -> Result<Self> {
        Self::build(bodies, geoms, excludes, pairs, filterparent, true, geom_name, broadphase_min)
    }

    /// As [`CollisionModel::new`], but dynamic candidate pairs that need the
    /// general convex collider are left out and listed in
    /// [`CollisionModel::unsupported`] instead of being an error (for models
    /// built with contacts disabled, whose geoms never collide).
    pub fn new_skipping_unsupported(
        bodies: &[CollisionBody],
        geoms: Vec<CollisionGeom>,
        excludes: &[[usize; 2]],
        pairs: Vec<ExplicitPair>,
        filterparent: bool,
        geom_name: &dyn Fn(usize) -> String,
    ) -> Result<Self> {
        Self::build(bodies, geoms, excludes, pairs, filterparent, false, geom_name, BROADPHASE_MIN_CANDIDATES)
    }

    /// Geom pairs left out by [`CollisionModel::new_skipping_unsupported`].
    pub fn unsupported(&self) -> &[[usize; 2]] {
        self.table.unsupported()
    }

    #[allow(clippy::too_many_arguments)]
    fn build(
        bodies: &[CollisionBody],
        geoms: Vec<CollisionGeom>,
        excludes: &[[usize; 2]],
        pairs: Vec<ExplicitPair>,
        filterparent: bool,
        refuse_convex: bool,
        geom_name: &dyn Fn(usize) -> String,
        broadphase_min: usize,
    ) -> Result<Self> {
        let nbody = bodies.len();
        if nbody == 0 {
            return Err(Error::invalid("collision model", "no bodies (the world body is required)"));
        }
        for (i, b) in bodies.iter().enumerate() {
            if (i > 0 && b.parent >= i) || (i == 0 && b.parent != 0) {
                return Err(Error::invalid(format!("collision model: body #{i}"), format!("parent {} does not precede it", b.parent)));
            }
        }
        // Weld groups: a body without joints moves with its parent; mocap
        // bodies and the world head their own group.
        let mut weld = vec![0usize; nbody];
        for i in 1..nbody {
            weld[i] = if bodies[i].has_joints || bodies[i].mocap { i } else { weld[bodies[i].parent] };
        }
        let parentid: Vec<usize> = bodies.iter().map(|b| b.parent).collect();
        let movable: Vec<bool> = (0..nbody).map(|b| bodies[weld[b]].has_joints).collect();
        let pair_geoms: Vec<[usize; 2]> = pairs.iter().map(|p| p.geom).collect();
        let mut out = Self { geoms, pairs, body_weldid: Vec::new(), table: CollisionTable::default() };
        let tb = TableBodies { parentid: &parentid, weldid: &weld, movable: &movable };
        out.table =
            CollisionTable::build_with_threshold(&out, tb, excludes, &pair_geoms, filterparent, refuse_convex, geom_name, broadphase_min)?;
        out.body_weldid = weld;
        Ok(out)
    }

    /// The collision model of a scene: geoms with their compiled sizes
    /// (fromto resolved), excludes by body name, pairs by geom name.
    pub fn from_scene(scene: &Scene) -> Result<Self> {
        let compiled = compiled::compile(scene)?;
        Self::from_compiled(scene, &compiled, true)
    }

    /// As [`CollisionModel::from_scene`], from the scene's already compiled
    /// quantities. With `refuse_convex` false, pairs that need the general
    /// convex collider are skipped (see [`CollisionModel::new_skipping_unsupported`]).
    pub fn from_compiled(scene: &Scene, compiled: &compiled::Compiled, refuse_convex: bool) -> Result<Self> {
        let bodies: Vec<CollisionBody> =
            scene.bodies.iter().map(|b| CollisionBody { parent: b.parent, has_joints: !b.joints.is_empty(), mocap: b.mocap }).collect();
        let mut geoms = Vec::new();
        for (i, body) in scene.bodies.iter().enumerate() {
            for (k, g) in body.geoms.iter().enumerate() {
                let size = compiled.geoms.get(i).and_then(|v| v.get(k)).map(|c| c.size).unwrap_or(g.size);
                geoms.push(CollisionGeom {
                    shape: GeomShape { kind: g.kind, size },
                    body: i,
                    contact: GeomContact {
                        contype: g.contype,
                        conaffinity: g.conaffinity,
                        condim: g.condim,
                        priority: g.priority,
                        friction: g.friction,
                        solmix: g.solmix,
                        solref: g.solref,
                        solimp: g.solimp,
                        margin: g.margin,
                        gap: g.gap,
                    },
                });
            }
        }
        let refs = SceneRefs::resolve(scene)?;
        let pairs = refs.pairs.iter().zip(&scene.pairs).map(|(&geom, p)| ExplicitPair { geom, params: scene_pair_params(p) }).collect();
        Self::build(
            &bodies,
            geoms,
            &refs.excludes,
            pairs,
            scene.option.flags.filterparent,
            refuse_convex,
            &|g| SceneRefs::geom_label_of(scene, g),
            BROADPHASE_MIN_CANDIDATES,
        )
    }

    /// The stored candidate pairs, explicit pairs first, then the others in
    /// geom order (empty in broadphase mode; see [`CollisionTable::candidates`]).
    pub fn candidates(&self) -> &[Candidate] {
        self.table.candidates()
    }

    /// Number of candidate pairs, in either mode.
    pub fn ncandidates(&self) -> usize {
        self.table.ncandidates()
    }

    /// How the table finds the pairs to test each step.
    pub fn mode(&self) -> CollisionMode {
        self.table.mode()
    }

    /// The structural table (candidates, contact bound).
    pub fn table(&self) -> &CollisionTable {
        &self.table
    }

    /// An upper bound on the contacts one step can produce; a [`Contacts`]
    /// of this capacity never overflows.
    pub fn max_contacts(&self) -> usize {
        self.table.max_contacts()
    }

    /// A contact buffer that never overflows for this model.
    pub fn contact_buffer(&self) -> Contacts {
        Contacts::with_capacity(self.table.max_contacts())
    }

    /// The parameters of a contact between geoms `a` and `b` from their
    /// attributes, as MuJoCo mixes them.
    pub fn mixed_params(&self, a: usize, b: usize) -> PairParams {
        mix(&self.geoms[a].contact, &self.geoms[b].contact)
    }

    /// One collision pass ([`CollisionTable::collide`] on this model's geoms).
    pub fn collide(
        &self,
        geom_xpos: &[f64],
        geom_xmat: &[f64],
        opt: &CollisionOptions,
        out: &mut Contacts,
    ) -> std::result::Result<usize, CollisionError> {
        self.table.collide(self, geom_xpos, geom_xmat, opt, out)
    }
}

/// The parameters of a scene's `<pair>`.
pub fn scene_pair_params(p: &mxt_scene::scene::ContactPair) -> PairParams {
    PairParams {
        condim: p.condim,
        friction: p.friction,
        solref: p.solref,
        solreffriction: p.solreffriction,
        solimp: p.solimp,
        margin: p.margin,
        gap: p.gap,
    }
}

/// A scene's excludes (body pairs) and explicit pairs (geom pairs) resolved
/// from names to ids, with errors naming the unknown ones.
pub struct SceneRefs {
    pub excludes: Vec<[usize; 2]>,
    pub pairs: Vec<[usize; 2]>,
}

impl SceneRefs {
    /// Resolves the scene's `<exclude>` and `<pair>` references.
    pub fn resolve(scene: &Scene) -> Result<Self> {
        let ctx = |what: &str| format!("{}: contact {what}", scene.model);
        let body_id =
            |name: &str, what: &str| scene.body_index(name).ok_or_else(|| Error::invalid(ctx(what), format!("unknown body '{name}'")));
        let mut excludes = Vec::with_capacity(scene.excludes.len());
        for e in &scene.excludes {
            excludes.push([body_id(&e.body1, "exclude")?, body_id(&e.body2, "exclude")?]);
        }
        let geom_id = |name: &str| {
            let mut n = 0;
            for body in &scene.bodies {
                for g in &body.geoms {
                    if !name.is_empty() && g.name == name {
                        return Ok(n);
                    }
                    n += 1;
                }
            }
            Err(Error::invalid(ctx("pair"), format!("unknown geom '{name}'")))
        };
        let mut pairs = Vec::with_capacity(scene.pairs.len());
        for p in &scene.pairs {
            pairs.push([geom_id(&p.geom1)?, geom_id(&p.geom2)?]);
        }
        Ok(Self { excludes, pairs })
    }

    /// How error messages name geom `g` of the scene.
    pub fn geom_label_of(scene: &Scene, g: usize) -> String {
        let mut n = 0;
        for body in &scene.bodies {
            for geom in &body.geoms {
                if n == g {
                    let name = if geom.name.is_empty() { format!("#{g} (body '{}')", body.name) } else { format!("'{}'", geom.name) };
                    return format!("{}: geom {name}", scene.model);
                }
                n += 1;
            }
        }
        format!("{}: geom #{g}", scene.model)
    }
}

fn unsupported(a: String, b: String, ka: GeomType, kb: GeomType) -> Error {
    Error::invalid(
        format!("collision: {a} and {b}"),
        format!(
            "{}-{} contacts need MuJoCo's general convex collider, which mxt does not implement; exclude the pair \
             (contype/conaffinity or <exclude>) or use supported shapes",
            ka.keyword(),
            kb.keyword()
        ),
    )
}

/// The bounding-sphere test (a plane against the other geom's sphere).
fn bounding_overlap(kind_a: GeomType, rbound_a: f64, pa: &GeomPose, rbound_b: f64, pb: &GeomPose, margin: f64) -> bool {
    if kind_a == GeomType::Plane {
        return dot(col(pa.mat, 2), sub(pb.pos, pa.pos)) <= rbound_b + margin;
    }
    norm(sub(pb.pos, pa.pos)) <= rbound_a + rbound_b + margin
}

/// MuJoCo's mixing of two geoms' contact attributes: the higher priority
/// wins condim, friction, solref and solimp; equal priorities take the
/// larger condim, the larger of each friction coefficient, and solref and
/// solimp averaged with solmix weights (solref element-wise minimum when
/// either is in the direct, non-positive format). Margins and gaps add.
pub fn mix(g1: &GeomContact, g2: &GeomContact) -> PairParams {
    let expand = |f: [f64; 3]| [f[0], f[0], f[1], f[2], f[2]];
    let (condim, friction, solref, solimp);
    if g1.priority != g2.priority {
        let g = if g1.priority > g2.priority { g1 } else { g2 };
        condim = g.condim;
        friction = expand(g.friction);
        solref = g.solref;
        solimp = g.solimp;
    } else {
        condim = g1.condim.max(g2.condim);
        friction = expand([g1.friction[0].max(g2.friction[0]), g1.friction[1].max(g2.friction[1]), g1.friction[2].max(g2.friction[2])]);
        let w = if g1.solmix < mxt_math::MINVAL && g2.solmix < mxt_math::MINVAL {
            0.5
        } else if g1.solmix < mxt_math::MINVAL {
            0.0
        } else if g2.solmix < mxt_math::MINVAL {
            1.0
        } else {
            g1.solmix / (g1.solmix + g2.solmix)
        };
        solref = if g1.solref[0] > 0.0 && g2.solref[0] > 0.0 {
            [w * g1.solref[0] + (1.0 - w) * g2.solref[0], w * g1.solref[1] + (1.0 - w) * g2.solref[1]]
        } else {
            [g1.solref[0].min(g2.solref[0]), g1.solref[1].min(g2.solref[1])]
        };
        let mut si = [0.0; 5];
        for k in 0..5 {
            si[k] = w * g1.solimp[k] + (1.0 - w) * g2.solimp[k];
        }
        solimp = si;
    }
    PairParams { condim, friction, solref, solreffriction: [0.0, 0.0], solimp, margin: g1.margin + g2.margin, gap: g1.gap + g2.gap }
}
