//! rpict's adaptive pixel sampling (`rpict.c` `render`, `fillscanline`,
//! `fillscanbar`, `fillsample`), restructured for batch tracing.
//!
//! Radiance computes pixels one at a time while it walks the image: a
//! quincunx grid of base samples on every `ystep`-th scanline, then midpoints
//! between samples wherever two neighbours differ by more than `-pt`, or
//! where the sample density of the base line above forces it ("carry-over"),
//! recursively, first along the base line, then vertically in the bar between
//! two base lines. Which midpoints get computed depends on pixel values, and
//! the carry-over makes later decisions depend on earlier ones.
//!
//! Here the walk is a deterministic *simulation* over a band ("chunk") of
//! bars, run against a memo of traced pixels. A pixel the simulation needs
//! but which has not been traced yet is recorded as a request and replaced by
//! a placeholder (its linear interpolation) so the walk can go on. After a
//! round, all requests are traced in one parallel batch and the walk is run
//! again from the chunk's start. When a round makes no requests, every
//! decision was taken on real values, so the result is exactly what the
//! sequential algorithm gives for these pixel values. Each pixel's value is a
//! pure function of its position (its jitter and random stream are derived
//! from the pixel), so tracing a pixel early or speculatively changes
//! nothing but the work done. The first missing pixel in walk order is always
//! a true need, so every round makes progress; in practice a chunk converges
//! in a handful of rounds (one per refinement level plus a few for the
//! carry-over chains).

/// One sample: colour in the output primaries and depth (effective ray distance).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Samp {
    /// Colour (`COLOR`, single precision as in Radiance).
    pub c: [f32; 3],
    /// Depth (`float` z value).
    pub z: f32,
    /// Placeholder: a pixel not traced yet, or interpolated from one.
    pub ph: bool,
    /// Tentative: the walk's decisions leading to this value may still change
    /// (they rest on sample counts not final yet).
    pub tent: bool,
}

/// Placeholder for a base sample not traced yet.
const UNKNOWN: Samp = Samp { c: [0.0; 3], z: 0.0, ph: true, tent: false };

/// Radiance's `bigdiff(c1, c2, md)` on single-precision colours.
#[inline]
pub fn bigdiff(c1: &[f32; 3], c2: &[f32; 3], md: f64) -> bool {
    (0..3).any(|i| ((c1[i] - c2[i]) as f64) > md * c2[i] as f64 || ((c2[i] - c1[i]) as f64) > md * c1[i] as f64)
}

/// Memo of traced pixels for the rows `ylo..=yhi` of one chunk.
pub struct Memo {
    /// Image width.
    pub xres: usize,
    /// Lowest row held.
    pub ylo: i32,
    /// Highest row held.
    pub yhi: i32,
    vals: Vec<Option<Samp>>,
    /// Per pixel: 0 = not asked for this round, 1 = guessed, 2 = requested.
    requested: Vec<u8>,
    /// Pixels the current round needs (decisions on final data), in walk order.
    pub requests: Vec<(i32, i32)>,
    /// Pixels the current round would need if its tentative decisions hold.
    pub guesses: Vec<(i32, i32)>,
    /// Pixels whose computation failed (marked in the output).
    pub failed: Vec<bool>,
    /// Failed pixels whose traced value the current round used, as `(x, y)`.
    pub failed_used: Vec<(i32, i32)>,
    /// Traced values the current round used (pixel computations of the walk).
    pub uses: usize,
}

impl Memo {
    /// An empty memo for rows `ylo..=yhi`.
    pub fn new(xres: usize, ylo: i32, yhi: i32) -> Memo {
        let n = xres * (yhi - ylo + 1).max(0) as usize;
        Memo { xres, ylo, yhi, vals: vec![None; n], requested: vec![0; n], requests: Vec::new(), guesses: Vec::new(), failed: vec![false; n], failed_used: Vec::new(), uses: 0 }
    }

    #[inline]
    fn idx(&self, x: i32, y: i32) -> Option<usize> {
        if x < 0 || x as usize >= self.xres || y < self.ylo || y > self.yhi {
            return None;
        }
        Some((y - self.ylo) as usize * self.xres + x as usize)
    }

    /// Store a traced value.
    pub fn set(&mut self, x: i32, y: i32, s: Samp, failed: bool) {
        if let Some(i) = self.idx(x, y) {
            self.vals[i] = Some(s);
            self.failed[i] = failed;
        }
    }

    /// Has this pixel been traced?
    pub fn is_known(&self, x: i32, y: i32) -> bool {
        self.idx(x, y).map(|i| self.vals[i].is_some()).unwrap_or(false)
    }

    /// The pixels not traced yet, top row first (what a wide device traces
    /// ahead of the walk's needs).
    pub fn unknown(&self) -> impl Iterator<Item = (i32, i32)> + '_ {
        (self.ylo..=self.yhi).rev().flat_map(move |y| (0..self.xres as i32).map(move |x| (x, y)))
            .filter(|&(x, y)| !self.is_known(x, y))
    }

    /// Start a new round: forget the requests of the last one.
    pub fn new_round(&mut self) {
        for &(x, y) in self.requests.iter().chain(self.guesses.iter()) {
            if let Some(i) = self.idx(x, y) {
                self.requested[i] = 0;
            }
        }
        self.requests.clear();
        self.guesses.clear();
        self.failed_used.clear();
        self.uses = 0;
    }

    /// `pixvalue`: the traced value, or record a request (a guess if not
    /// `sure`) and return the placeholder `ph`.
    #[inline]
    fn pix(&mut self, x: i32, y: i32, ph: Samp, sure: bool) -> Samp {
        match self.idx(x, y) {
            Some(i) => match self.vals[i] {
                Some(mut s) => {
                    if sure {
                        self.uses += 1;
                        if self.failed[i] {
                            self.failed_used.push((x, y));
                        }
                    }
                    s.tent = !sure;
                    s
                }
                None => {
                    let want = if sure { 2 } else { 1 };
                    if self.requested[i] < want {
                        // (a pixel guessed earlier this round may be needed now:
                        // it is then in both lists)
                        self.requested[i] = want;
                        if sure {
                            self.requests.push((x, y));
                        } else {
                            self.guesses.push((x, y));
                        }
                    }
                    ph
                }
            },
            None => ph,
        }
    }
}

/// Sampling settings of one frame.
#[derive(Clone, Copy, Debug)]
pub struct Params {
    /// `-pt` (`maxdiff`).
    pub maxdiff: f64,
    /// Depth differences take part in the decisions (only with `-z`, as in Radiance).
    pub use_z: bool,
}

/// The walk's state between chunks (what `render` keeps in its locals).
#[derive(Clone, Debug)]
pub struct WalkState {
    /// Current base line (`scanbar[0]`), final values.
    pub top: Vec<Samp>,
    /// Row of `top`; before the first line is computed, the row it will have.
    pub ypos: i32,
    /// Current vertical step (shrinks at the bottom).
    pub ystep: i32,
    /// Horizontal step `hstep`.
    pub hstep: i32,
    /// Sample densities of the last base line (`sampdens`), if `hstep > 2`.
    pub sd: Option<Vec<(i32, bool)>>,
    /// `fillscanline`'s call counter (static in Radiance: it runs on across frames).
    pub nc: u64,
    /// True once the first base line has been computed.
    pub started: bool,
    /// True when the frame is complete.
    pub done: bool,
}

impl WalkState {
    /// State at the start of a frame whose first computed row is `ypos`.
    pub fn new(xres: usize, ypos: i32, psample: i32, nc: u64) -> WalkState {
        let hstep = (psample * 140 + 49) / 99;
        let ystep = (psample * 99 + 70) / 140;
        let sd = if hstep > 2 { Some(vec![(hstep, true); xres / hstep as usize + 3]) } else { None };
        WalkState { top: vec![Samp::default(); xres], ypos, ystep, hstep, sd, nc, started: false, done: false }
    }

    /// The rows a walk of at most `nbars` bars from this state touches:
    /// `(lowest, highest)`.
    pub fn row_span(&self, nbars: usize) -> (i32, i32) {
        let mut ypos = self.ypos;
        let mut ystep = self.ystep;
        let mut n = 0;
        while n < nbars {
            ypos -= ystep;
            if ypos <= -ystep {
                ypos += ystep;
                break;
            }
            if ypos < 0 {
                ystep += ypos;
                ypos = 0;
            }
            n += 1;
        }
        (ypos, self.ypos)
    }
}

/// A hook applied to every finished bar before it is output (small-source drawing).
/// Arguments: bar rows (index 0 = row `y0`), `y0`, bar height `ysiz`.
pub type BarHook<'a> = &'a dyn Fn(&mut [Vec<Samp>], i32, i32);

/// Output of one walk over a chunk.
pub struct ChunkOut {
    /// Finished rows, top to bottom, with their row numbers.
    pub rows: Vec<(i32, Vec<Samp>)>,
    /// State after the chunk.
    pub state: WalkState,
}

/// Walk up to `nbars` bars from `start` against `memo` (one round). When the
/// memo's request list is empty afterwards, the output is final.
pub fn walk(start: &WalkState, nbars: usize, memo: &mut Memo, p: Params, hook: Option<BarHook>) -> ChunkOut {
    let mut st = start.clone();
    let xres = memo.xres;
    let mut rows = Vec::new();
    let mut w = Walker { m: memo, p };
    if !st.started {
        let mut line = vec![Samp::default(); xres];
        w.fillscanline(&mut line, &mut st.sd, st.ypos, st.hstep, &mut st.nc);
        st.top = line;
        st.started = true;
    }
    let mut n = 0;
    while n < nbars {
        let mut ypos = st.ypos - st.ystep;
        if ypos <= -st.ystep {
            // frame finished: the last base line is output as is
            rows.push((st.ypos, st.top.clone()));
            st.done = true;
            break;
        }
        if ypos < 0 {
            st.ystep += ypos;
            ypos = 0;
        }
        let ystep = st.ystep as usize;
        let mut bar: Vec<Vec<Samp>> = Vec::with_capacity(ystep + 1);
        bar.push(vec![Samp::default(); xres]);
        for _ in 1..ystep {
            bar.push(vec![Samp::default(); xres]);
        }
        bar.push(std::mem::take(&mut st.top));
        w.fillscanline(&mut bar[0], &mut st.sd, ypos, st.hstep, &mut st.nc);
        w.fillscanbar(&mut bar, ypos, ystep);
        if let Some(h) = hook {
            h(&mut bar, ypos, ystep as i32);
        }
        for j in (1..=ystep).rev() {
            rows.push((ypos + j as i32, std::mem::take(&mut bar[j])));
        }
        st.top = std::mem::take(&mut bar[0]);
        st.ypos = ypos;
        n += 1;
    }
    if !st.done && st.ypos - st.ystep <= -st.ystep {
        rows.push((st.ypos, st.top.clone()));
        st.done = true;
    }
    ChunkOut { rows, state: st }
}

struct Walker<'a> {
    m: &'a mut Memo,
    p: Params,
}

impl Walker<'_> {
    /// `fillscanline`: base samples of row `y` and the refinement between them.
    /// Counts travel with a flag saying whether they are final (`sure`).
    fn fillscanline(&mut self, line: &mut [Samp], sd: &mut Option<Vec<(i32, bool)>>, y: i32, xstep0: i32, nc: &mut u64) {
        let xres = line.len() as i32;
        if xres == 0 {
            return;
        }
        let mut xstep = xstep0;
        let mut bl = (xstep, true);
        let mut b = (xstep, true);
        line[0] = self.m.pix(0, y, UNKNOWN, true);
        *nc += 1;
        let odd = *nc & 1 == 1;
        let mut i = if odd { xstep } else { xstep / 2 };
        let mut k = 0usize;
        while i < xres - 1 + xstep {
            if i >= xres {
                xstep += xres - 1 - i;
                i = xres - 1;
            }
            line[i as usize] = self.m.pix(i, y, UNKNOWN, true);
            if let Some(sd) = sd.as_ref() {
                let a = sd.get(k).copied().unwrap_or((0, true));
                let c = sd.get(k + 1).copied().unwrap_or((0, true));
                b = (a.0.max(c.0), a.1 && c.1);
            }
            if i <= xstep {
                b = self.fillsample(&mut line[0..=i as usize], 0, y, i, 0, b.0 / 2, b.1);
            } else {
                let s = (i - xstep) as usize;
                b = self.fillsample(&mut line[s..=i as usize], i - xstep, y, xstep, 0, b.0 / 2, b.1);
            }
            if let Some(sd) = sd.as_mut() {
                if let Some(e) = sd.get_mut(k) {
                    *e = if odd { bl } else { b };
                }
                k += 1;
            }
            bl = b;
            i += xstep;
        }
        if odd {
            if let Some(e) = sd.as_mut().and_then(|sd| sd.get_mut(k)) {
                *e = bl;
            }
        }
    }

    /// `fillscanbar`: vertical refinement between two base lines, column by column.
    fn fillscanbar(&mut self, bar: &mut [Vec<Samp>], y: i32, ysize: usize) {
        let xres = bar[0].len();
        let mut vline = vec![Samp::default(); ysize + 1];
        let mut b = (ysize as i32, true);
        for i in 0..xres {
            vline[0] = bar[0][i];
            vline[ysize] = bar[ysize][i];
            b = self.fillsample(&mut vline, i as i32, y, 0, ysize as i32, b.0 / 2, b.1);
            for j in 1..ysize {
                bar[j][i] = vline[j];
            }
        }
    }

    /// `fillsample`: compute or interpolate the midpoint of `col[0]..col[len]`
    /// and recurse; returns the number of pixels computed, and whether that
    /// number is final. `bsure` says whether the carry-over `b` is final.
    #[allow(clippy::too_many_arguments)]
    fn fillsample(&mut self, col: &mut [Samp], x: i32, y: i32, xlen: i32, ylen: i32, b: i32, bsure: bool) -> (i32, bool) {
        let len = if xlen > 0 { xlen } else { ylen };
        if len <= 1 {
            return (0, true);
        }
        let l = len as usize;
        let h = l >> 1;
        let (a, e) = (col[0], col[l]);
        let zdiff = self.p.use_z && 2.0 * ((a.z - e.z).abs() as f64) > self.p.maxdiff * ((a.z + e.z) as f64);
        // interpolated value (also the placeholder for a pixel not traced yet)
        let ratio = h as f64 / l as f64;
        let mut m = e;
        for c in 0..3 {
            m.c[c] = (m.c[c] as f64 * ratio) as f32;
        }
        m.z = (m.z as f64 * ratio) as f32;
        let r2 = 1.0 - ratio;
        for c in 0..3 {
            let t = (a.c[c] as f64 * r2) as f32;
            m.c[c] += t;
        }
        m.z = (m.z as f64 + a.z as f64 * r2) as f32;
        m.ph = a.ph || e.ph;
        m.tent = a.tent || e.tent;
        let diff = zdiff || bigdiff(&a.c, &e.c, self.p.maxdiff);
        let compute = b > 0 || diff;
        // the decision is final if b is final and (forced or) both values
        // are known and final
        let sure = bsure && (b > 0 || (!m.ph && !m.tent));
        let ncut = if compute && (sure || !m.ph) {
            // computed; when not final, on real (if tentative) values: a guess
            let mut ph = m;
            ph.ph = true;
            ph.tent = !sure;
            col[h] = self.m.pix(x + (xlen >> 1), y + (ylen >> 1), ph, sure);
            1
        } else {
            // interpolated, or (on placeholders) a guess without a request:
            // those placeholders come from pending requests
            col[h] = m;
            col[h].tent |= !sure;
            compute as i32
        };
        let (n1, s1) = self.fillsample(&mut col[0..=h], x, y, xlen >> 1, ylen >> 1, (b - 1) / 2, bsure);
        let (n2, s2) = self.fillsample(&mut col[h..=l], x + (xlen >> 1), y + (ylen >> 1), xlen - (xlen >> 1), ylen - (ylen >> 1), b / 2, bsure);
        (ncut + n1 + n2, sure && s1 && s2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Straightforward sequential transcription-free reference: the same walk
    /// where every pixel is "traced" on demand (no rounds).
    fn sequential(xres: usize, yres: usize, ps: i32, f: &dyn Fn(i32, i32) -> Samp) -> (Vec<Vec<Samp>>, usize) {
        let mut memo = Memo::new(xres, 0, yres as i32 - 1);
        let mut st = WalkState::new(xres, yres as i32 - 1, ps, 0);
        let p = Params { maxdiff: 0.05, use_z: false };
        let mut rows = Vec::new();
        let mut traced = 0;
        while !st.done {
            // one bar at a time, tracing requests until the bar converges
            let out = loop {
                memo.new_round();
                let out = walk(&st, 1, &mut memo, p, None);
                if memo.requests.is_empty() {
                    break out;
                }
                let req = memo.requests.clone();
                for (x, y) in req {
                    memo.set(x, y, f(x, y), false);
                    traced += 1;
                }
            };
            rows.extend(out.rows);
            st = out.state;
        }
        let mut img = vec![Vec::new(); yres];
        for (y, r) in rows {
            img[y as usize] = r;
        }
        (img, traced)
    }

    fn field(x: i32, y: i32) -> Samp {
        let v = if (x - 20).pow(2) + (y - 15).pow(2) < 64 { 5.0 } else { 1.0 + 0.01 * x as f32 };
        Samp { c: [v, v * 0.5, v * 0.25], z: 1.0, ph: false, tent: false }
    }

    #[test]
    fn ps1_is_every_pixel() {
        let (img, traced) = sequential(37, 23, 1, &field);
        assert_eq!(traced, 37 * 23);
        for (y, r) in img.iter().enumerate() {
            for (x, s) in r.iter().enumerate() {
                assert_eq!(*s, field(x as i32, y as i32));
            }
        }
    }

    #[test]
    fn chunked_equals_bar_by_bar() {
        let (a, _) = sequential(53, 41, 4, &field);
        // whole image in one chunk
        let mut memo = Memo::new(53, 0, 40);
        let st = WalkState::new(53, 40, 4, 0);
        let p = Params { maxdiff: 0.05, use_z: false };
        let out = loop {
            memo.new_round();
            let out = walk(&st, 1000, &mut memo, p, None);
            if memo.requests.is_empty() {
                break out;
            }
            for (x, y) in memo.requests.clone() {
                memo.set(x, y, field(x, y), false);
            }
        };
        assert!(out.state.done);
        assert_eq!(out.rows.len(), 41);
        for (y, r) in out.rows {
            assert_eq!(r, a[y as usize], "row {y}");
        }
    }

    #[test]
    fn adaptive_computes_fewer_and_refines_edges() {
        let (img, traced) = sequential(64, 48, 4, &field);
        assert!(traced < 64 * 48 / 2, "traced {traced}");
        // the disc's centre is found
        assert_eq!(img[15][20].c[0], 5.0);
    }
}
