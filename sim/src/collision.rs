//! Collision detection with MuJoCo 4.0.1's results: which geom pairs are
//! checked, the contacts each pair produces (count, position, frame,
//! distance) and the contact parameters.
//!
//! The module works on plain data. A [`CollisionModel`] is built once (from
//! a [`Scene`] or from per-body and per-geom descriptions) and holds the
//! static list of candidate geom pairs that pass MuJoCo's structural filters
//! (same body, parent-child, excluded body pairs, contype/conaffinity,
//! static-static), plus the explicit `<pair>`s. Each step,
//! [`CollisionModel::collide`] takes the global geom poses (MuJoCo's
//! `geom_xpos`, `geom_xmat`), runs the bounding-sphere test and the narrow
//! phase on every candidate, mixes the contact parameters and fills a
//! preallocated [`Contacts`] buffer; nothing allocates.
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
/// beyond the capacity are counted, never silently lost.
#[derive(Clone, Debug)]
pub struct Contacts {
    list: Vec<Contact>,
    capacity: usize,
    dropped: usize,
}

impl Contacts {
    /// An empty list that holds up to `capacity` contacts.
    pub fn with_capacity(capacity: usize) -> Self {
        Self { list: Vec::with_capacity(capacity), capacity, dropped: 0 }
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

/// The structural part of collision detection, derived once from the
/// geoms, bodies, excludes and explicit pairs: the candidate pairs that
/// pass MuJoCo's static filters, the most contacts they can produce and the
/// pairs left out for want of a collider. It holds no geom attributes: the
/// per-step pass reads those from a [`CollisionGeoms`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CollisionTable {
    candidates: Vec<Candidate>,
    max_contacts: usize,
    unsupported: Vec<[usize; 2]>,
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

/// Most candidate pairs a model may have (8 Mi, 256 MiB of table): mxt has
/// no broadphase structure yet and tests every candidate every step, so a
/// model past this is refused when built rather than allocating without
/// bound (3000 free boxes on a plane have 4.5 M).
pub const MAX_CANDIDATES: usize = 8 << 20;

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

impl CollisionTable {
    /// Builds the candidate list from the geoms of `geoms`, the bodies, the
    /// excluded body pairs and the explicit geom pairs (whose parameters
    /// `geoms` gives by index). `filterparent` is the option flag (fixed
    /// here, as the candidate structure is). With `refuse_convex`, a dynamic
    /// candidate that needs MuJoCo's general convex collider is an error
    /// naming the geoms (skipping it would change the physics); otherwise it
    /// is left out and listed in [`CollisionTable::unsupported`].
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
        let nbody = bodies.parentid.len();
        let ngeom = geoms.ngeom();
        let weld = bodies.weldid;
        let movable = |b: usize| bodies.movable[b];
        let kind = |g: usize| geoms.shape(g).kind;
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

        let weldparent = |b: usize| weld[bodies.parentid[weld[b]]];
        let excluded = |b1: usize, b2: usize| excludes.iter().any(|e| (e[0] == b1 && e[1] == b2) || (e[0] == b2 && e[1] == b1));
        let mut candidates = Vec::new();
        let mut skipped = Vec::new();
        for (p, pair) in pairs.iter().enumerate() {
            let (a, b) = (pair[0].min(pair[1]), pair[0].max(pair[1]));
            candidates.push(Candidate { geom: ordered(&kind, a, b), pair: Some(p) });
        }
        let attrs: Vec<GeomContact> = (0..ngeom).map(|g| geoms.contact(g)).collect();
        for a in 0..ngeom {
            for b in a + 1..ngeom {
                if explicit.contains(&(a, b)) {
                    continue;
                }
                let (b1, b2) = (geoms.body(a), geoms.body(b));
                let (w1, w2) = (weld[b1], weld[b2]);
                if w1 == w2 || excluded(b1, b2) || (!movable(b1) && !movable(b2)) {
                    continue;
                }
                if filterparent && ((w1 != 0 && weldparent(b2) == w1) || (w2 != 0 && weldparent(b1) == w2)) {
                    continue;
                }
                let (ga, gb) = (&attrs[a], &attrs[b]);
                if ga.contype & gb.conaffinity == 0 && gb.contype & ga.conaffinity == 0 {
                    continue;
                }
                let (ka, kb) = (kind(a), kind(b));
                if candidates.len() >= MAX_CANDIDATES {
                    return Err(Error::invalid(
                        "collision model",
                        format!(
                            "more than {MAX_CANDIDATES} candidate geom pairs (collision::MAX_CANDIDATES; {ngeom} geoms): mxt-sim \
                             tests every candidate pair every step and has no broadphase yet; filter pairs with \
                             contype/conaffinity or <exclude>"
                        ),
                    ));
                }
                match collider(ka, kb) {
                    Collider::Analytic => candidates.push(Candidate { geom: ordered(&kind, a, b), pair: None }),
                    Collider::None => {}
                    Collider::Convex if refuse_convex => return Err(unsupported(geom_name(a), geom_name(b), ka, kb)),
                    Collider::Convex => skipped.push(ordered(&kind, a, b)),
                }
            }
        }
        let max_contacts = candidates.iter().map(|c| max_pair_contacts(kind(c.geom[0]), kind(c.geom[1]))).sum();
        Ok(Self { candidates, max_contacts, unsupported: skipped })
    }

    /// The candidate pairs, explicit pairs first, then the others in geom order.
    pub fn candidates(&self) -> &[Candidate] {
        &self.candidates
    }

    /// An upper bound on the contacts one step can produce; a [`Contacts`]
    /// of this capacity never overflows.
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
    pub fn params(geoms: &dyn CollisionGeoms, cand: &Candidate) -> PairParams {
        match cand.pair {
            Some(p) => geoms.pair_params(p),
            None => mix(&geoms.contact(cand.geom[0]), &geoms.contact(cand.geom[1])),
        }
    }

    /// One collision pass over the candidates: fills `out` with the contacts
    /// of every candidate pair at the given global geom poses (`geom_xpos`:
    /// 3 per geom, `geom_xmat`: 9 per geom, row-major), reading shapes,
    /// bounding radii, attributes and pair parameters from `geoms`. Returns
    /// the contact count, or an overflow error (the buffer then holds the
    /// first `capacity` contacts and [`Contacts::dropped`] tells how many
    /// did not fit).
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
        let pose = |g: usize| {
            let mut p = GeomPose { pos: [0.0; 3], mat: [0.0; 9] };
            p.pos.copy_from_slice(&geom_xpos[3 * g..3 * g + 3]);
            p.mat.copy_from_slice(&geom_xmat[9 * g..9 * g + 9]);
            p
        };
        let mut pre = PreContacts::new();
        for cand in &self.candidates {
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
                continue;
            }
            pre.clear();
            narrow::collide(&sa, &pa, &sb, &pb, detect, &mut pre);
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
        if out.dropped > 0 {
            return Err(CollisionError::Overflow { found: out.list.len() + out.dropped, capacity: out.capacity });
        }
        Ok(out.len())
    }
}

impl CollisionModel {
    /// Builds the candidate list.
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
        Self::build(bodies, geoms, excludes, pairs, filterparent, true, geom_name)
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
        Self::build(bodies, geoms, excludes, pairs, filterparent, false, geom_name)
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
        out.table = CollisionTable::build(&out, tb, excludes, &pair_geoms, filterparent, refuse_convex, geom_name)?;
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
        Self::build(&bodies, geoms, &refs.excludes, pairs, scene.option.flags.filterparent, refuse_convex, &|g| {
            SceneRefs::geom_label_of(scene, g)
        })
    }

    /// The candidate pairs, explicit pairs first, then the others in geom order.
    pub fn candidates(&self) -> &[Candidate] {
        self.table.candidates()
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
