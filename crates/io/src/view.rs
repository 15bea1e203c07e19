//! Views (`image.c`): the `-v*` options, view files, `setview` checks, `viewray`
//! ray generation, `normaspect`, and the `VIEW=` text.
//! OWNER: io helper. Signatures below are the contract; bodies pending.

/// View projection type (`-vtv -vtl -vta -vth -vts -vtc`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ViewType { Perspective, Parallel, Angular, Hemispherical, Planisphere, Cylindrical }

/// A Radiance view, as given (before [`View::setup`] derives the image-plane vectors).
#[derive(Clone, Debug, PartialEq)]
pub struct View {
    pub vtype: ViewType,
    pub vp: [f64; 3],
    pub vdir: [f64; 3],
    pub vup: [f64; 3],
    pub horiz: f64,
    pub vert: f64,
    pub hoff: f64,
    pub voff: f64,
    pub vfore: f64,
    pub vaft: f64,
    /// Derived by `setup`: focal distance |vd|, unit vdir, scaled h and v vectors, hn2, vn2.
    pub vdist: f64,
    pub hvec: [f64; 3],
    pub vvec: [f64; 3],
    pub hn2: f64,
    pub vn2: f64,
}

impl Default for View {
    /// Radiance's default view (`-vtv -vp 0 0 0 -vd 0 1 0 -vu 0 0 1 -vh 45 -vv 45`).
    fn default() -> Self {
        View { vtype: ViewType::Perspective, vp: [0.0; 3], vdir: [0.0, 1.0, 0.0], vup: [0.0, 0.0, 1.0],
            horiz: 45.0, vert: 45.0, hoff: 0.0, voff: 0.0, vfore: 0.0, vaft: 0.0,
            vdist: 1.0, hvec: [0.0; 3], vvec: [0.0; 3], hn2: 0.0, vn2: 0.0 }
    }
}

/// Parse one view option at `args[0]` (`-vtv`, `-vp x y z`, `-vf file`, ...) into `view`.
/// Returns the number of words used, `Ok(0)` if `args[0]` is not a view option.
pub fn parse_view_arg(_view: &mut View, _args: &[String]) -> Result<usize, String> { todo!() }
