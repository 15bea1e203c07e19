//! Linear register code for the global-frame part of each root.
//!
//! The lowered node tree ([`E`]) of a root is flattened into a sequence of
//! [`Op`]s over a register file, executed by one loop (no recursion, no
//! per-node call). Lazily evaluated parts (`if`, `select`, division by zero,
//! variable caches) become forward jumps. Anything rare (out-of-line calls,
//! `min`/`max`, noise, `atan2`, channels by number, ...) is one [`Oc::Tree`]
//! op that evaluates the node with the tree handlers, so those keep their
//! exact behaviour.
//!
//! Evaluation order, values and `errno` effects are those of the tree walk:
//! every op does what the handler of its node does, in the same order. Two
//! liberties are taken, both without observable effect:
//!
//! * a cached variable (or frame-local argument) whose evaluation is certain
//!   to have happened earlier on every path to a use (its first use
//!   dominates the later one) is read from the register its first use left,
//!   instead of checking the cache (the cache is set once per evaluation and
//!   never changes afterwards, so the value is the same);
//! * the `errno = 0` a library call does before evaluating its arguments is
//!   moved onto the call's own op when the argument code does not touch
//!   `errno` (the `m` mask), or dropped when the argument code's first
//!   operation on every path resets `errno` itself.

use super::{lib_fns, Ctx, NodeId, E, EDOM, ERANGE, GLOBAL};
use crate::lib_fns::LibFn;
use std::collections::{HashMap, HashSet};
use std::sync::atomic::{AtomicU64, Ordering};

/// Largest static depth of a root compiled to linear code.
const MAX_ROOT_DEPTH: u32 = 1_000;
/// Largest linear code (all roots of a program together).
const MAX_OPS: usize = 200_000;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub(crate) enum Oc {
    /// return `r[a]`
    Ret,
    /// cached global `a` with body `arg(n)`, `n` present and finite, its value in `r[b]`
    VarArgK,
    /// `errno = 0`
    ClrE,
    Mov,
    Neg,
    Add,
    Sub,
    Mul,
    /// `r[a] / r[b]`, denominator checked
    Div,
    /// denominator `r[b]` zero or NaN: errno = ERANGE, `r[d] = r[b]`, skip `a` ops
    DivChk,
    /// `r[a] / r[b]` (denominator known good)
    DivNC,
    Pow,
    Sqrt,
    Exp,
    Sin,
    Cos,
    Acos,
    /// other unary library function `l`
    Un,
    /// `lib_end(r[a])` (an `if` / `select` / `Wrap` result)
    Wrap,
    /// `acos(bound(k, r[a], r[b]))`
    AcosBound,
    /// `bound(k, r[a], r[b])`
    Bound,
    /// jump `d` ops unless `r[a] > 0`
    Jnp,
    /// jump `d` ops unless `r[a] + r[b] > 0`
    JnpAdd,
    /// jump `d` ops unless `r[a] - r[b] > 0`
    JnpSub,
    /// jump `d` ops if `r[a] > 0`
    Jp,
    /// jump `d` ops if `r[a] + r[b] > 0`
    JpAdd,
    /// jump `d` ops if `r[a] - r[b] > 0`
    JpSub,
    /// jump `d` ops
    Jmp,
    /// `r[e] = r[c]`, then as `Jnp`, `JnpAdd`, ... (a hoisted `if` branch)
    MJnp,
    MJnpAdd,
    MJnpSub,
    MJp,
    MJpAdd,
    MJpSub,
    /// global cache `a`: hit: `r[d]` = value, skip `b` ops; miss: mark
    VarChk,
    /// `r[d] = r[b]`, stored in global cache `a`
    VarEnd,
    /// `r[d]` = value of global cache `a` (a self reference while it is computed)
    VarRead,
    /// frame-local cache `a`: hit: `r[d]` = value, skip `b` ops
    LocChk,
    /// `r[d] = r[b]`, stored in frame-local cache `a`
    LocEnd,
    /// `select` on `r[a]` with `b` choices: jump into the table after it
    Sel,
    /// `r[d]` = tree evaluation of node `a`
    Tree,
    /// nothing (only while optimising: removed before the code runs)
    Nop,
    // Pairs of arithmetic ops (the first one's result `t` read only by the
    // second): `t = r[a] x r[b]`, then `r[d] = t y r[c]` (`..L`) or
    // `r[d] = r[c] y t` (`..R`); x, y named Add Sub Mul Div (no division first).
    AddAddL, AddAddR, AddSubL, AddSubR, AddMulL, AddMulR, AddDivL, AddDivR,
    SubAddL, SubAddR, SubSubL, SubSubR, SubMulL, SubMulR, SubDivL, SubDivR,
    MulAddL, MulAddR, MulSubL, MulSubR, MulMulL, MulMulR, MulDivL, MulDivR,
    /// `r[d] = r[a] * r[b] + r[c] * r[e]` (a `Mul` and a `MulAdd..` pair)
    Dot2,
}

/// One operation: opcode, errno mask (`errno &= m` first: 0 resets), library
/// function, destination and operands (registers, forward jump offsets;
/// cache slots and node ids as `a | c << 16`). `bad`: a field did not fit.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Op {
    o: Oc,
    m: u8,
    l: LibFn,
    bad: bool,
    d: u16,
    a: u16,
    b: u16,
    c: u16,
    /// second destination (`MJ..` ops)
    e: u16,
}

/// Registers of a program's linear code (constants, loads and temporaries).
pub(crate) const NREG: usize = 1024;
const RMASK: usize = NREG - 1;

/// Linear code of a program: per root its entry point.
#[derive(Clone, Debug, Default)]
pub(crate) struct Vm {
    pub code: Vec<Op>,
    pub entries: Vec<Entry>,
    /// Values read from the environment when a root starts.
    pub loads: Vec<Load>,
    pub consts: Vec<(u32, f64)>,
    /// Identifies the register file contents (constants) of this code; never 0.
    pub id: u64,
    /// Registers the code uses (`0..nregs`): what a switch between programs resets.
    pub nregs: u32,
}

/// Where a root's code starts and which loads it needs.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Entry {
    root: NodeId,
    pc: u32,
    /// channel loads `loads[.0...1]`, then `arg(0)` loads `loads[.1...2]`,
    /// then argument loads `loads[.2...3]`
    loads: (u32, u32, u32, u32),
    /// the largest `n` of the argument loads
    maxarg: i32,
}

/// Register `reg` = channel `n` or `arg(n)` (the latter present and finite,
/// else the root is evaluated by the tree).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Load {
    reg: u32,
    chan: bool,
    n: i32,
}

impl Vm {
    #[inline]
    pub(crate) fn entry(&self, root: NodeId) -> Option<Entry> {
        self.entries.iter().find(|e| e.root == root).copied()
    }
}

static NEXT_ID: AtomicU64 = AtomicU64::new(1);

fn op(o: Oc, d: u32, a: u32, b: u32) -> Op {
    let bad = d > 0xffff || b > 0xffff;
    Op { o, m: 0xff, l: LibFn::If, bad, d: d as u16, a: a as u16, b: b as u16, c: (a >> 16) as u16, e: 0 }
}
/// `a | c << 16` of an op (slot or node id).
#[inline(always)]
fn wide(o: &Op) -> usize {
    o.a as usize | (o.c as usize) << 16
}

/// Whether `o` neither reads nor writes `errno` (with mask `m` kept).
fn transparent(x: &Op) -> bool {
    use Oc::*;
    match x.o {
        Mov | Neg | Add | Sub | Mul | DivNC | Jmp | VarChk | VarEnd | VarRead | LocChk | LocEnd | Nop | Dot2 => true,
        Jnp | JnpAdd | JnpSub | Jp | JpAdd | JpSub | MJnp | MJnpAdd | MJnpSub | MJp | MJpAdd | MJpSub => x.m == 0xff,
        _ if is_pair(x.o) => true,
        _ => false,
    }
}
/// Whether `o` sets `errno` to 0 before anything else it does.
fn resets_first(x: &Op) -> bool {
    use Oc::*;
    match x.o {
        ClrE => true,
        _ if has_mask(x.o) => x.m == 0,
        _ => false,
    }
}
fn is_jump(x: &Op) -> bool {
    matches!(x.o, Oc::DivChk | Oc::Jnp | Oc::JnpAdd | Oc::JnpSub | Oc::Jp | Oc::JpAdd | Oc::JpSub | Oc::Jmp | Oc::VarChk | Oc::LocChk | Oc::Sel) || is_mj(x.o)
}
/// Ops that start with `errno &= m`.
fn has_mask(o: Oc) -> bool {
    use Oc::*;
    matches!(o, Pow | Sqrt | Exp | Sin | Cos | Acos | Un | Wrap | AcosBound | Bound | Sel | Jnp | JnpAdd | JnpSub | Jp | JpAdd | JpSub | Ret | Div | DivChk) || is_mj(o)
}
fn is_mj(o: Oc) -> bool {
    matches!(o, Oc::MJnp | Oc::MJnpAdd | Oc::MJnpSub | Oc::MJp | Oc::MJpAdd | Oc::MJpSub)
}
fn is_pair(o: Oc) -> bool {
    (Oc::AddAddL as u8..=Oc::MulDivR as u8).contains(&(o as u8))
}
/// The pair op for `t = a x b` (`x`: Add, Sub or Mul) followed by `t y c`
/// (`left`) or `c y t` (`y`: Add, Sub, Mul or DivNC).
fn pair(x: Oc, y: Oc, left: bool) -> Option<Oc> {
    use Oc::*;
    const T: [Oc; 24] = [AddAddL, AddAddR, AddSubL, AddSubR, AddMulL, AddMulR, AddDivL, AddDivR, SubAddL, SubAddR, SubSubL, SubSubR, SubMulL, SubMulR, SubDivL, SubDivR, MulAddL, MulAddR, MulSubL, MulSubR, MulMulL, MulMulR, MulDivL, MulDivR];
    let i = match x {
        Add => 0,
        Sub => 1,
        Mul => 2,
        _ => return None,
    };
    let j = match y {
        Add => 0,
        Sub => 1,
        Mul => 2,
        DivNC => 3,
        _ => return None,
    };
    Some(T[i * 8 + j * 2 + (!left) as usize])
}
/// Registers op `x` reads.
fn reads(x: &Op, f: &mut impl FnMut(u16)) {
    use Oc::*;
    match x.o {
        Ret | Mov | Neg | Sqrt | Exp | Sin | Cos | Acos | Un | Wrap | Jnp | Jp | Sel => f(x.a),
        VarArgK | DivChk | VarEnd | LocEnd => f(x.b),
        Add | Sub | Mul | Div | DivNC | Pow | JnpAdd | JnpSub | JpAdd | JpSub => {
            f(x.a);
            f(x.b)
        }
        AcosBound | Bound => {
            f(x.a);
            f(x.b);
            f(x.c)
        }
        ClrE | Jmp | VarChk | LocChk | VarRead | Tree | Nop => {}
        Dot2 => {
            f(x.a);
            f(x.b);
            f(x.c);
            f(x.e)
        }
        MJnp | MJp => {
            f(x.c);
            f(x.a)
        }
        MJnpAdd | MJnpSub | MJpAdd | MJpSub => {
            f(x.c);
            f(x.a);
            f(x.b)
        }
        _ => {
            // pairs
            f(x.a);
            f(x.b);
            f(x.c)
        }
    }
}
/// The register op `x` may write.
fn writes(x: &Op) -> Option<u16> {
    use Oc::*;
    match x.o {
        Ret | VarArgK | ClrE | Jnp | JnpAdd | JnpSub | Jp | JpAdd | JpSub | Jmp | Nop => None,
        MJnp | MJnpAdd | MJnpSub | MJp | MJpAdd | MJpSub => Some(x.e),
        _ => Some(x.d),
    }
}
/// The forward jump offset of `x`, if it has one.
fn jump_off(x: &mut Op) -> Option<&mut u16> {
    use Oc::*;
    match x.o {
        Jmp | Jnp | JnpAdd | JnpSub | Jp | JpAdd | JpSub | MJnp | MJnpAdd | MJnpSub | MJp | MJpAdd | MJpSub => Some(&mut x.d),
        DivChk => Some(&mut x.a),
        VarChk | LocChk => Some(&mut x.b),
        _ => None,
    }
}

#[derive(Clone, Copy, PartialEq, Eq, Hash)]
enum Cache {
    Var(u32),
    Loc(u32),
}

/// Values computed on every path to the current point: caches (their
/// register) and pure arithmetic on registers (`(op, a, b)`: its register).
#[derive(Clone, Default)]
struct Known {
    caches: HashMap<Cache, u32>,
    ops: HashMap<(u8, u32, u32), u32>,
}

struct Gen<'a> {
    code: &'a [E],
    pool: &'a [NodeId],
    bound: &'a dyn Fn(NodeId) -> Option<(NodeId, f64, f64)>,
    out: Vec<Op>,
    consts: HashMap<u64, u32>,
    nregs: u32,
    /// what is certainly computed on every path to here
    dom: Known,
    busy: Vec<Cache>,
    fail: bool,
    /// `pure` roots (see [`optimise`]): caches with ops emitted so far
    pure: bool,
    seen: HashSet<Cache>,
    /// the value of the last `emit` is its own `lib_end` (a library call's
    /// result, or +0): a `lib_end` of it right after changes nothing
    clean: bool,
    clean_next: bool,
    /// registers of the channels and arguments the current root reads
    chans: HashMap<u32, u32>,
    args: HashMap<i32, u32>,
}

impl Gen<'_> {
    fn chan(&mut self, c: u32) -> u32 {
        if let Some(&r) = self.chans.get(&c) {
            return r;
        }
        let r = self.reg();
        self.chans.insert(c, r);
        r
    }
    fn arg(&mut self, n: i32) -> u32 {
        if let Some(&r) = self.args.get(&n) {
            return r;
        }
        let r = self.reg();
        self.args.insert(n, r);
        r
    }
    fn reg(&mut self) -> u32 {
        self.nregs += 1;
        self.nregs - 1
    }
    fn konst(&mut self, v: f64) -> u32 {
        if let Some(&r) = self.consts.get(&v.to_bits()) {
            return r;
        }
        let r = self.reg();
        self.consts.insert(v.to_bits(), r);
        r
    }
    fn push(&mut self, o: Op) -> usize {
        if self.out.len() >= MAX_OPS || o.bad {
            self.fail = true;
        }
        self.out.push(o);
        self.out.len() - 1
    }
    /// Point the forward jump at `at` to the next op.
    fn patch(&mut self, at: usize, field: u8) {
        let off = self.out.len() - at - 1;
        if off > 0xffff {
            self.fail = true;
        }
        let o = &mut self.out[at];
        match field {
            b'd' => o.d = off as u16,
            b'a' => o.a = off as u16,
            _ => o.b = off as u16,
        }
    }
    fn dst(&mut self, d: Option<u32>) -> u32 {
        d.unwrap_or_else(|| self.reg())
    }
    /// The `errno = 0` at `p` (pushed before a library call's operand code):
    /// settle it before pushing the call's op `x` (returned with its mask).
    fn lib(&mut self, p: usize, mut x: Op) -> usize {
        let rest = &self.out[p + 1..];
        if rest.iter().all(transparent) {
            self.out.remove(p);
            x.m = 0;
        } else {
            let first = rest.iter().position(|o| !transparent(o) || is_jump(o));
            if first.is_some_and(|i| resets_first(&rest[i])) {
                self.out.remove(p);
            }
        }
        self.push(x)
    }
    fn clr(&mut self) -> usize {
        self.push(op(Oc::ClrE, 0, 0, 0))
    }

    /// Pure arithmetic `o` on registers `a`, `b`: reused when known.
    fn arith(&mut self, o: Oc, want: Option<u32>, a: u32, b: u32) -> u32 {
        if let Some(&r) = self.dom.ops.get(&(o as u8, a, b)) {
            return r;
        }
        let d = self.dst(want);
        self.push(op(o, d, a, b));
        self.dom.ops.insert((o as u8, a, b), d);
        d
    }

    /// Code computing node `id` (into `want` where it can); its register.
    fn emit(&mut self, id: NodeId, want: Option<u32>) -> u32 {
        let r = self.emit1(id, want);
        self.clean = std::mem::take(&mut self.clean_next) || self.consts.get(&0) == Some(&r);
        r
    }

    fn emit1(&mut self, id: NodeId, want: Option<u32>) -> u32 {
        if self.fail {
            return 0;
        }
        let Some(&e) = self.code.get(id as usize) else {
            self.fail = true;
            return 0;
        };
        match e {
            E::Num(v) => self.konst(v),
            E::RNum(v) => {
                self.clr();
                self.konst(v)
            }
            // channels and arguments are read at the start (pure reads)
            E::Chan(c) => self.chan(c),
            // arg(n) present and finite: errno = 0 and the value
            E::ArgK(n) => {
                self.clr();
                self.arg(n)
            }
            E::Var(k, b) => self.cached(Cache::Var(k), b, want),
            E::Local(k, b) => self.cached(Cache::Loc(k), b, want),
            E::Neg(a) => {
                let ra = self.emit(a, None);
                self.arith(Oc::Neg, want, ra, 0)
            }
            E::Add(a, b) | E::Sub(a, b) | E::Mul(a, b) => {
                let ra = self.emit(a, None);
                let rb = self.emit(b, None);
                let o = match e {
                    E::Add(..) => Oc::Add,
                    E::Sub(..) => Oc::Sub,
                    _ => Oc::Mul,
                };
                self.arith(o, want, ra, rb)
            }
            E::AddK(a, k) | E::SubK(a, k) | E::MulK(a, k) => {
                let ra = self.emit(a, None);
                let rk = self.konst(k);
                let o = match e {
                    E::AddK(..) => Oc::Add,
                    E::SubK(..) => Oc::Sub,
                    _ => Oc::Mul,
                };
                self.arith(o, want, ra, rk)
            }
            E::KAdd(k, b) | E::KSub(k, b) | E::KMul(k, b) => {
                let rk = self.konst(k);
                let rb = self.emit(b, None);
                let o = match e {
                    E::KAdd(..) => Oc::Add,
                    E::KSub(..) => Oc::Sub,
                    _ => Oc::Mul,
                };
                self.arith(o, want, rk, rb)
            }
            E::CMul(c, b) => {
                let t = self.chan(c);
                let rb = self.emit(b, None);
                self.arith(Oc::Mul, want, t, rb)
            }
            E::Div(a, b) => {
                let rb = self.emit(b, None);
                let d = self.dst(want);
                let p = self.push(op(Oc::DivChk, d, 0, rb));
                // the numerator's code is skipped by a zero denominator:
                // what it computes is not known afterwards
                let saved = self.dom.clone();
                let ra = self.emit(a, None);
                if self.out.len() == p + 1 {
                    self.out[p] = op(Oc::Div, d, ra, rb);
                } else {
                    self.dom = saved;
                    // a zero denominator skips the numerator and the division
                    self.push(op(Oc::DivNC, d, ra, rb));
                    self.patch(p, b'a');
                }
                d
            }
            E::DivK(a, k) => {
                let ra = self.emit(a, None);
                let rk = self.konst(k);
                self.arith(Oc::DivNC, want, ra, rk)
            }
            E::Pow(a, b) => {
                let p = self.clr();
                let rb = self.emit(b, None);
                let ra = self.emit(a, None);
                let d = self.dst(want);
                self.lib(p, op(Oc::Pow, d, ra, rb));
                self.clean_next = true;
                d
            }
            E::PowK(a, k) => {
                let p = self.clr();
                let ra = self.emit(a, None);
                let rk = self.konst(k);
                let d = self.dst(want);
                self.lib(p, op(Oc::Pow, d, ra, rk));
                self.clean_next = true;
                d
            }
            E::Un(l, a) => {
                if l == LibFn::Acos {
                    if let Some((x, k1, k2)) = (self.bound)(a) {
                        // acos(bound(k1, x, k2)): both resets come before x
                        let p = self.clr();
                        let rx = self.emit(x, None);
                        let (r1, r2) = (self.konst(k1), self.konst(k2));
                        let d = self.dst(want);
                        self.lib(p, Op { c: r1 as u16, ..op(Oc::AcosBound, d, rx, r2) });
                        self.clean_next = true;
                        return d;
                    }
                }
                let p = self.clr();
                let ra = self.emit(a, None);
                let d = self.dst(want);
                let o = match l {
                    LibFn::Sqrt => Oc::Sqrt,
                    LibFn::Exp => Oc::Exp,
                    LibFn::Sin => Oc::Sin,
                    LibFn::Cos => Oc::Cos,
                    LibFn::Acos => Oc::Acos,
                    _ => Oc::Un,
                };
                self.lib(p, Op { l, ..op(o, d, ra, 0) });
                self.clean_next = true;
                d
            }
            E::Wrap(a) => {
                let p = self.clr();
                let ra = self.emit(a, None);
                let d = self.dst(want);
                self.lib(p, op(Oc::Wrap, d, ra, 0));
                self.clean_next = true;
                d
            }
            E::If(c, a, b) => {
                if let Some((x, k1, k2)) = (self.bound)(id) {
                    let p = self.clr();
                    let rx = self.emit(x, None);
                    let (r1, r2) = (self.konst(k1), self.konst(k2));
                    let d = self.dst(want);
                    self.lib(p, Op { c: r1 as u16, ..op(Oc::Bound, d, rx, r2) });
                    self.clean_next = true;
                    return d;
                }
                let d = self.dst(want);
                let p = self.clr();
                let rc = self.emit(c, None);
                // the jump, fused with a last `+`/`-` that computed the condition
                let mut j = op(Oc::Jnp, 0, rc, 0);
                if let Some(last) = self.out.last().copied() {
                    if last.d as u32 == rc && matches!(last.o, Oc::Add | Oc::Sub) && self.out.len() > p + 1 && !self.consts.values().any(|&r| r == rc) {
                        self.out.pop();
                        // rc is not computed now: nothing may reuse it
                        self.dom.ops.retain(|_, r| *r != rc);
                        j = op(if last.o == Oc::Add { Oc::JnpAdd } else { Oc::JnpSub }, 0, last.a as u32, last.b as u32);
                    }
                }
                let jp = self.lib(p, j);
                let saved = self.dom.clone();
                let ra = self.emit(a, Some(d));
                let clean = self.clean;
                if ra != d {
                    self.push(op(Oc::Mov, d, ra, 0));
                }
                let jm = self.push(op(Oc::Jmp, 0, 0, 0));
                self.patch(jp, b'd');
                self.dom = saved.clone();
                let rb = self.emit(b, Some(d));
                let clean = clean && self.clean;
                if rb != d {
                    self.push(op(Oc::Mov, d, rb, 0));
                }
                self.patch(jm, b'd');
                self.dom = saved;
                // the if's lib_end, unless both branches' values are their own
                if !clean {
                    self.push(op(Oc::Wrap, d, d, 0));
                }
                self.clean_next = true;
                d
            }
            E::Select(s, n) if n >= 1 => {
                let Some(args) = self.pool.get(s as usize..(s + n) as usize) else {
                    self.fail = true;
                    return 0;
                };
                let args = args.to_vec();
                let d = self.dst(want);
                let p = self.clr();
                let ra = self.emit(args[0], None);
                self.lib(p, op(Oc::Sel, d, ra, n));
                // table: entry 0 for the result computed by `Sel`, then one per choice
                let tab: Vec<usize> = (0..n).map(|_| self.push(op(Oc::Jmp, 0, 0, 0))).collect();
                let saved = self.dom.clone();
                let mut ends = vec![tab[0]];
                for (i, &arg) in args.iter().enumerate().skip(1) {
                    self.patch(tab[i], b'd');
                    self.dom = saved.clone();
                    let r = self.emit(arg, Some(d));
                    if r != d {
                        self.push(op(Oc::Mov, d, r, 0));
                    }
                    if i + 1 < args.len() {
                        ends.push(self.push(op(Oc::Jmp, 0, 0, 0)));
                    }
                }
                for j in ends {
                    self.patch(j, b'd');
                }
                self.dom = saved;
                self.push(op(Oc::Wrap, d, d, 0));
                self.clean_next = true;
                d
            }
            _ => {
                let d = self.dst(want);
                self.push(op(Oc::Tree, d, id, 0));
                d
            }
        }
    }

    fn cached(&mut self, c: Cache, body: NodeId, want: Option<u32>) -> u32 {
        if let Some(&r) = self.dom.caches.get(&c) {
            return r;
        }
        let d = self.dst(want);
        if self.busy.contains(&c) {
            match c {
                // a self reference sees the value marked before its body ran
                Cache::Var(k) => {
                    self.push(op(Oc::VarRead, d, k, 0));
                }
                Cache::Loc(_) => self.fail = true,
            }
            return d;
        }
        // in a pure root nothing but this code touches the caches: the first
        // time one comes up in the code it cannot have been computed yet
        let first = self.pure && self.seen.insert(c);
        match (c, self.code.get(body as usize)) {
            (Cache::Var(k), Some(&E::ArgK(n))) => {
                let r = self.arg(n);
                self.push(op(Oc::VarArgK, 0, k, r));
                self.dom.caches.insert(c, r);
                return r;
            }
            _ => {
                let (chk, end, k) = match c {
                    Cache::Var(k) => (Oc::VarChk, Oc::VarEnd, k),
                    Cache::Loc(k) => (Oc::LocChk, Oc::LocEnd, k),
                };
                self.busy.push(c);
                if first {
                    // no check; what the body computes stays known
                    let r = self.emit(body, Some(d));
                    self.busy.pop();
                    self.push(op(end, d, k, r));
                } else {
                    let p = self.push(op(chk, d, k, 0));
                    let saved = self.dom.clone();
                    let r = self.emit(body, Some(d));
                    self.dom = saved;
                    self.busy.pop();
                    self.push(op(end, d, k, r));
                    // a hit skips the body and the end op
                    self.patch(p, b'b');
                }
            }
        }
        self.dom.caches.insert(c, d);
        d
    }
}

/// Linear code for `roots` (those it can be built for).
pub(crate) fn build(code: &[E], pool: &[NodeId], roots: &[NodeId], depth: &[u32], bound: &dyn Fn(NodeId) -> Option<(NodeId, f64, f64)>) -> Vm {
    let mut g = Gen {
        code,
        pool,
        bound,
        out: Vec::new(),
        consts: HashMap::new(),
        nregs: 0,
        dom: Known::default(),
        pure: false,
        seen: HashSet::new(),
        clean: false,
        clean_next: false,
        busy: Vec::new(),
        fail: false,
        chans: HashMap::new(),
        args: HashMap::new(),
    };
    let mut entries: Vec<Entry> = Vec::new();
    let mut loads = Vec::new();
    for &r in roots {
        if entries.iter().any(|e| e.root == r) || depth.get(r as usize).is_none_or(|&d| d > MAX_ROOT_DEPTH) {
            continue;
        }
        let start = g.out.len();
        let nregs = g.nregs;
        // first as a pure root; again as an impure one if it needs the tree
        let mut pure = roots.len() == 1;
        let ok = loop {
            g.dom = Known::default();
            g.chans.clear();
            g.args.clear();
            g.seen.clear();
            g.pure = pure;
            let v = g.emit(r, None);
            g.push(op(Oc::Ret, 0, v, 0));
            let bad = g.fail || g.nregs as usize > NREG;
            let retry = !bad && pure && g.out[start..].iter().any(|o| o.o == Oc::Tree);
            if bad || retry {
                g.out.truncate(start);
                g.nregs = nregs;
                g.consts.retain(|_, r| *r < nregs);
                g.fail = false;
            }
            if retry {
                pure = false;
                continue;
            }
            break !bad;
        };
        if !ok {
            continue;
        }
        let mut seg = g.out.split_off(start);
        optimise(&mut seg, pure);
        if !valid(&seg) {
            continue;
        }
        g.out.extend(seg);
        let l0 = loads.len() as u32;
        let mut ls: Vec<Load> = g.chans.iter().map(|(&n, &reg)| Load { reg, chan: true, n: n as i32 }).collect();
        ls.extend(g.args.iter().map(|(&n, &reg)| Load { reg, chan: false, n }));
        ls.sort_by_key(|l| (!l.chan, l.n));
        let nchan = ls.iter().filter(|l| l.chan).count() as u32;
        let narg0 = ls.iter().filter(|l| !l.chan && l.n < 1).count() as u32;
        let maxarg = ls.iter().filter(|l| !l.chan).map(|l| l.n).max().unwrap_or(0);
        loads.extend(ls);
        entries.push(Entry { root: r, pc: start as u32, loads: (l0, l0 + nchan, l0 + nchan + narg0, loads.len() as u32), maxarg });
    }
    let consts = g.consts.iter().map(|(&b, &r)| (r, f64::from_bits(b))).collect();
    Vm { code: g.out, entries, loads, consts, id: NEXT_ID.fetch_add(1, Ordering::Relaxed), nregs: g.nregs.min(NREG as u32) }
}

/// Whether a root's code `seg` stays inside itself and its register file:
/// every op's successors are in `seg` (the last op is `Ret`), every register
/// it reads or writes is below [`NREG`]. `exec` relies on it.
fn valid(seg: &[Op]) -> bool {
    let mut sc = Vec::new();
    let mut ok = seg.last().is_some_and(|o| o.o == Oc::Ret);
    for (pc, o) in seg.iter().enumerate() {
        succs(o, pc, &mut sc);
        ok &= sc.iter().all(|&s| s < seg.len()) && o.o != Oc::Nop;
        reads(o, &mut |r| ok &= (r as usize) < NREG);
        ok &= writes(o).is_none_or(|r| (r as usize) < NREG);
        if o.o == Oc::Sel {
            // `exec` goes straight to where the table's jumps go
            ok &= o.b >= 1 && seg.get(pc + 1..=pc + o.b as usize).is_some_and(|t| t.iter().all(|j| j.o == Oc::Jmp));
        }
    }
    ok
}

/// Successors of the op at `pc` (all jumps go forward).
fn succs(o: &Op, pc: usize, out: &mut Vec<usize>) {
    out.clear();
    let n = pc + 1;
    match o.o {
        Oc::Ret => {}
        Oc::Jmp => out.push(n + o.d as usize),
        Oc::Jnp | Oc::JnpAdd | Oc::JnpSub | Oc::Jp | Oc::JpAdd | Oc::JpSub => out.extend([n, n + o.d as usize]),
        _ if is_mj(o.o) => out.extend([n, n + o.d as usize]),
        Oc::DivChk => out.extend([n, n + o.a as usize]),
        Oc::VarChk | Oc::LocChk => out.extend([n, n + o.b as usize]),
        Oc::Sel => out.extend((0..o.b as usize).map(|i| n + i)),
        _ => out.push(n),
    }
}

/// Positions some op jumps to (other than by falling through).
fn targets(code: &[Op]) -> Vec<bool> {
    let mut t = vec![false; code.len() + 1];
    let mut sc = Vec::new();
    for (pc, o) in code.iter().enumerate() {
        succs(o, pc, &mut sc);
        for &s in &sc {
            if s != pc + 1 || o.o == Oc::Sel {
                if let Some(x) = t.get_mut(s) {
                    *x = true;
                }
            }
        }
    }
    t
}

/// Drop the `Nop`s, jumps re-aimed.
fn compact(code: &mut Vec<Op>) {
    let n = code.len();
    let mut newpos = vec![0u32; n + 1];
    let mut k = 0u32;
    for i in 0..n {
        newpos[i] = k;
        k += (code[i].o != Oc::Nop) as u32;
    }
    newpos[n] = k;
    let old = std::mem::take(code);
    for (i, mut o) in old.into_iter().enumerate() {
        if o.o == Oc::Nop {
            continue;
        }
        if let Some(off) = jump_off(&mut o) {
            *off = (newpos[(i + 1 + *off as usize).min(n)] - newpos[i] - 1) as u16;
        }
        code.push(o);
    }
}

/// Clean-up of one root's code: cache checks that always miss and stores
/// nobody reads (`pure`: the root is the program's only one and all of it is
/// linear code, so no other evaluation looks at the caches during this one),
/// then `errno = 0` ops whose value is overwritten before it is read, then
/// fusions of neighbouring ops.
fn optimise(code: &mut Vec<Op>, pure: bool) {
    if pure {
        static_caches(code);
    }
    errno_liveness(code);
    compact(code);
    sink_clears(code);
    compact(code);
    neg_jumps(code);
    div_checks(code);
    compact(code);
    hoist_moves(code);
    compact(code);
    pairs(code);
    compact(code);
    dots(code);
    compact(code);
    tail_copies(code);
    sink_clears(code);
    compact(code);
    // the copies' own neighbours
    pairs(code);
    compact(code);
    dots(code);
    compact(code);
}

/// Longest straight tail (up to its `Ret`) copied in place of a jump to it.
const MAX_TAIL: usize = 8;

/// A `Jmp` (not a `select` table entry) to a short straight tail that ends
/// the root is replaced by a copy of the tail.
fn tail_copies(code: &mut Vec<Op>) {
    let n = code.len();
    // per position: length of the straight tail from there (0: none)
    let mut tail = vec![0usize; n + 1];
    for pc in (0..n).rev() {
        let o = &code[pc];
        tail[pc] = if o.o == Oc::Ret {
            1
        } else if !is_jump(o) && tail[pc + 1] > 0 && tail[pc + 1] < MAX_TAIL {
            tail[pc + 1] + 1
        } else {
            0
        };
    }
    let mut table = vec![false; n];
    for (pc, o) in code.iter().enumerate() {
        if o.o == Oc::Sel {
            table.iter_mut().skip(pc + 1).take(o.b as usize).for_each(|t| *t = true);
        }
    }
    let copy = |pc: usize| {
        let o = &code[pc];
        let t = pc + 1 + o.d as usize;
        (o.o == Oc::Jmp && !table[pc] && t < n && tail[t] > 0).then_some(t)
    };
    if (0..n).all(|pc| copy(pc).is_none()) {
        return;
    }
    let mut newpos = vec![0usize; n + 1];
    let mut k = 0;
    for (pc, p) in newpos.iter_mut().enumerate().take(n) {
        *p = k;
        k += copy(pc).map_or(1, |t| tail[t]);
    }
    newpos[n] = k;
    let mut out = Vec::with_capacity(k);
    for pc in 0..n {
        if let Some(t) = copy(pc) {
            out.extend_from_slice(&code[t..t + tail[t]]);
            continue;
        }
        let mut o = code[pc];
        if let Some(off) = jump_off(&mut o) {
            let to = newpos[(pc + 1 + *off as usize).min(n)] - newpos[pc] - 1;
            if to > 0xffff {
                return;
            }
            *off = to as u16;
        }
        out.push(o);
    }
    *code = out;
}

/// In a pure root: per cache, whether it is set at each of its ops is known
/// from the code alone (a forward pass over the paths: set on none or on all
/// of them); where it is for all of its ops, the cache itself goes: checks
/// that must miss are dropped, stores become moves, and an argument cache's
/// first evaluation becomes its `errno = 0` (later ones nothing).
fn static_caches(code: &mut [Op]) {
    let key = |o: &Op| match o.o {
        Oc::VarChk | Oc::VarEnd | Oc::VarRead | Oc::VarArgK => Some(Cache::Var(wide(o) as u32)),
        Oc::LocChk | Oc::LocEnd => Some(Cache::Loc(wide(o) as u32)),
        _ => None,
    };
    let mut ids: HashMap<Cache, usize> = HashMap::new();
    let mut self_ref = HashSet::new();
    for o in code.iter() {
        if let Some(c) = key(o) {
            let n = ids.len();
            ids.entry(c).or_insert(n);
            if o.o == Oc::VarRead {
                self_ref.insert(c);
            }
        }
    }
    let (n, nk) = (code.len(), ids.len());
    let nw = nk.div_ceil(64);
    if nk == 0 || n.saturating_mul(nw) > 1 << 22 {
        return;
    }
    // per op: caches maybe / certainly set before it
    let mut maybe = vec![0u64; (n + 1) * nw];
    let mut must = vec![0u64; (n + 1) * nw];
    let mut reached = vec![false; n + 1];
    reached[0] = true;
    let mut ok = vec![true; nk];
    for c in &self_ref {
        ok[ids[c]] = false;
    }
    let mut sc = Vec::new();
    let (mut m_out, mut u_out) = (vec![0u64; nw], vec![0u64; nw]);
    for pc in 0..n {
        if !reached[pc] {
            continue;
        }
        let o = &code[pc];
        m_out.copy_from_slice(&maybe[pc * nw..(pc + 1) * nw]);
        u_out.copy_from_slice(&must[pc * nw..(pc + 1) * nw]);
        if let Some(c) = key(o) {
            let k = ids[&c];
            let (w, b) = (k / 64, 1u64 << (k % 64));
            let (mb, mu) = (m_out[w] & b != 0, u_out[w] & b != 0);
            match o.o {
                Oc::VarChk | Oc::LocChk if mb => ok[k] = false,
                Oc::VarArgK if mb && !mu => ok[k] = false,
                _ => {}
            }
            if o.o != Oc::LocChk {
                m_out[w] |= b;
                u_out[w] |= b;
            }
        }
        succs(o, pc, &mut sc);
        for &s in &sc {
            let s = s.min(n);
            let (mi, ui) = (&mut maybe[s * nw..(s + 1) * nw], &mut must[s * nw..(s + 1) * nw]);
            if !reached[s] {
                reached[s] = true;
                mi.copy_from_slice(&m_out);
                ui.copy_from_slice(&u_out);
            } else {
                mi.iter_mut().zip(&m_out).for_each(|(a, b)| *a |= b);
                ui.iter_mut().zip(&u_out).for_each(|(a, b)| *a &= b);
            }
        }
    }
    for pc in 0..n {
        let o = code[pc];
        let Some(c) = key(&o) else { continue };
        let k = ids[&c];
        if !ok[k] {
            continue;
        }
        let set = maybe[pc * nw + k / 64] & (1 << (k % 64)) != 0;
        code[pc] = match o.o {
            Oc::VarEnd | Oc::LocEnd if o.d != o.b => op(Oc::Mov, o.d as u32, o.b as u32, 0),
            Oc::VarArgK if reached[pc] && !set => op(Oc::ClrE, 0, 0, 0),
            _ => op(Oc::Nop, 0, 0, 0),
        };
    }
    // the other caches: a store no later op on any path looks at is a move
    // (backwards: caches whose stored value may be read later)
    let mut live = vec![0u64; (n + 1) * nw];
    let mut out = vec![0u64; nw];
    for pc in (0..n).rev() {
        let o = code[pc];
        succs(&o, pc, &mut sc);
        out.iter_mut().for_each(|w| *w = 0);
        for &s in &sc {
            let s = s.min(n);
            out.iter_mut().zip(&live[s * nw..(s + 1) * nw]).for_each(|(a, b)| *a |= b);
        }
        if let Some(c) = key(&o) {
            let k = ids[&c];
            let (w, b) = (k / 64, 1u64 << (k % 64));
            match o.o {
                Oc::VarEnd | Oc::LocEnd if !ok[k] && !self_ref.contains(&c) && out[w] & b == 0 => {
                    code[pc] = if o.d != o.b { op(Oc::Mov, o.d as u32, o.b as u32, 0) } else { op(Oc::Nop, 0, 0, 0) };
                }
                Oc::VarEnd | Oc::LocEnd => out[w] &= !b,
                _ => out[w] |= b,
            }
        }
        live[pc * nw..(pc + 1) * nw].copy_from_slice(&out);
    }
}

/// `errno` liveness, backwards (live: the value may be read later): drop
/// `errno = 0` ops whose value nobody reads.
fn errno_liveness(code: &mut [Op]) {
    let n = code.len();
    let mut live_in = vec![true; n + 1];
    let mut sc = Vec::new();
    for pc in (0..n).rev() {
        let o = &code[pc];
        succs(o, pc, &mut sc);
        let out = sc.iter().any(|&s| live_in.get(s).copied().unwrap_or(true));
        live_in[pc] = match o.o {
            Oc::ClrE => {
                if !out {
                    code[pc].o = Oc::Nop;
                }
                false
            }
            _ if resets_first(o) => false,
            Oc::Div | Oc::DivChk | Oc::VarArgK => out,
            _ if transparent(o) => out,
            _ => true,
        };
    }
}

/// `errno = 0` followed (on its only path) by ops that leave `errno` alone,
/// then an op that starts with `errno &= m`: that one does the reset.
fn sink_clears(code: &mut [Op]) {
    let t = targets(code);
    for i in 0..code.len() {
        if code[i].o != Oc::ClrE {
            continue;
        }
        let mut j = i + 1;
        while j < code.len() && !t[j] && transparent(&code[j]) && !is_jump(&code[j]) {
            j += 1;
        }
        if j < code.len() && !t[j] && has_mask(code[j].o) {
            code[j].m = 0;
            code[i].o = Oc::Nop;
        }
    }
}

/// How often each register is read in `code`.
fn read_counts(code: &[Op]) -> Vec<u32> {
    let mut n = vec![0u32; NREG];
    for o in code {
        reads(o, &mut |r| n[r as usize & RMASK] += 1);
    }
    n
}

/// Per register: whether every op that reads it reads it once, right after
/// an arithmetic op that writes it (and nothing jumps to the reader): such a
/// value lives only between two neighbours (in each copy of a copied tail).
fn local_reads(code: &[Op]) -> Vec<bool> {
    let t = targets(code);
    let mut local = vec![true; NREG];
    for (k, o) in code.iter().enumerate() {
        let mut n = [0u8; 8];
        let mut rs = [0u16; 8];
        let mut m = 0;
        reads(o, &mut |r| {
            if m < 8 {
                rs[m] = r;
                m += 1;
            }
        });
        for i in 0..m {
            n[i] = rs[..m].iter().filter(|&&r| r == rs[i]).count() as u8;
        }
        for i in 0..m {
            let r = rs[i];
            let prev = k.checked_sub(1).map(|p| code[p]);
            let ok = n[i] == 1
                && !t[k]
                && prev.is_some_and(|p| writes(&p) == Some(r) && (matches!(p.o, Oc::Add | Oc::Sub | Oc::Mul | Oc::Neg | Oc::Dot2) || is_pair(p.o)));
            if !ok {
                local[r as usize & RMASK] = false;
            }
        }
    }
    local
}

/// Whether register `t` is not read from `k` on (before it is written again
/// or the root returns), following the straight code from `k`; where that
/// reaches a jump, whether all of `t`'s reads are local ones.
fn dead_from(code: &[Op], k: usize, t: u16, local: &[bool]) -> bool {
    for o in &code[k.min(code.len())..] {
        let mut read = false;
        reads(o, &mut |r| read |= r == t);
        if read {
            return false;
        }
        if o.o == Oc::Ret {
            return true;
        }
        if is_jump(o) {
            break;
        }
        if writes(o) == Some(t) {
            return true;
        }
    }
    local[t as usize & RMASK]
}

/// `t = -x` read only by the next op `jump unless t + y > 0`: `y - x`.
fn neg_jumps(code: &mut [Op]) {
    let t = targets(code);
    let nr = read_counts(code);
    for i in 0..code.len().saturating_sub(1) {
        let (x, j) = (code[i], code[i + 1]);
        if x.o != Oc::Neg || t[i + 1] || nr[x.d as usize & RMASK] != 1 || !matches!(j.o, Oc::JnpAdd | Oc::JpAdd) || j.a == j.b || (j.a != x.d && j.b != x.d) {
            continue;
        }
        let y = if j.a == x.d { j.b } else { j.a };
        let o = if j.o == Oc::JnpAdd { Oc::JnpSub } else { Oc::JpSub };
        code[i + 1] = Op { o, a: y, b: x.a, ..j };
        code[i].o = Oc::Nop;
    }
}

/// Per position: how many ops jump to it (other than by falling through).
fn target_counts(code: &[Op], from: usize, to: usize, tc: &mut [u32]) {
    let mut sc = Vec::new();
    for (pc, o) in code.iter().enumerate().take(to).skip(from) {
        succs(o, pc, &mut sc);
        for &s in &sc {
            if s != pc + 1 || o.o == Oc::Sel {
                if let Some(x) = tc.get_mut(s) {
                    *x += 1;
                }
            }
        }
    }
}

/// A denominator check that skips only the division after it (the
/// numerator's code went away): one checked division.
fn div_checks(code: &mut [Op]) {
    let t = targets(code);
    for i in 0..code.len().saturating_sub(1) {
        let (x, y) = (code[i], code[i + 1]);
        if x.o == Oc::DivChk && x.a == 1 && y.o == Oc::DivNC && y.d == x.d && y.b == x.b && !t[i + 1] {
            code[i] = Op { o: Oc::Div, a: y.a, ..x };
            code[i + 1].o = Oc::Nop;
        }
    }
}

/// `if` with a one-move branch: `jump unless c; A; jump end; move d` becomes
/// `move d; jump to end unless c; A` (and `jump unless c; move d; jump end;
/// B` becomes `move d; jump to end if c; B`), where the other branch ends
/// by writing `d` on all of its paths and does not read it, and nothing
/// else jumps into the `if`.
fn hoist_moves(code: &mut [Op]) {
    let n = code.len();
    let mut tc = vec![0u32; n + 1];
    target_counts(code, 0, n, &mut tc);
    let mut inner = vec![0u32; n + 1];
    for i in 0..n {
        let j0 = code[i];
        let inv = match j0.o {
            Oc::Jnp => Oc::Jp,
            Oc::JnpAdd => Oc::JpAdd,
            Oc::JnpSub => Oc::JpSub,
            Oc::Jp => Oc::Jnp,
            Oc::JpAdd => Oc::JnpAdd,
            Oc::JpSub => Oc::JnpSub,
            _ => continue,
        };
        let els = i + 1 + j0.d as usize;
        // the jump over the else branch, just before it
        if els < i + 3 || els >= n || code[els - 1].o != Oc::Jmp {
            continue;
        }
        let end = els + code[els - 1].d as usize;
        let mv = |k: usize| code[k].o == Oc::Mov;
        // the branch that is not a move (first, last op), the move's position,
        // the new conditional jump
        let (body, m, jo) = if mv(els) && end == els + 1 {
            ((i + 1, els - 2), els, j0.o)
        } else if mv(i + 1) && els == i + 3 && end > els && end <= n {
            ((els, end - 1), i + 1, inv)
        } else {
            continue;
        };
        let mo = code[m];
        let d = mo.d;
        let mut ok = mo.a != d && body.0 <= body.1;
        reads(&j0, &mut |r| ok &= r != d);
        // the body: no read of d, the last op writes d, no jump inside leaves it early
        for (k, &o) in code.iter().enumerate().take(body.1 + 1).skip(body.0) {
            let mut o = o;
            reads(&o, &mut |r| ok &= r != d);
            if let Some(off) = jump_off(&mut o) {
                ok &= k + 1 + (*off as usize) <= body.1;
            }
            ok &= o.o != Oc::Sel && o.o != Oc::Ret;
        }
        let last = code[body.1];
        ok &= writes(&last) == Some(d) && !is_jump(&last) && last.o != Oc::DivChk;
        if !ok {
            continue;
        }
        // nothing from outside jumps into the region (but the jump to else)
        target_counts(code, i, end, &mut inner);
        let outside = (i + 1..end).any(|k| tc[k] != inner[k]);
        (i..=end).for_each(|k| inner[k] = 0);
        if outside {
            continue;
        }
        let body_ops: Vec<Op> = code[body.0..=body.1].to_vec();
        let mj = match jo {
            Oc::Jnp => Oc::MJnp,
            Oc::JnpAdd => Oc::MJnpAdd,
            Oc::JnpSub => Oc::MJnpSub,
            Oc::Jp => Oc::MJp,
            Oc::JpAdd => Oc::MJpAdd,
            _ => Oc::MJpSub,
        };
        code[i] = op(Oc::Nop, 0, 0, 0);
        code[i + 1] = Op { o: mj, d: body_ops.len() as u16, c: mo.a, e: d, ..j0 };
        code[i + 2..i + 2 + body_ops.len()].copy_from_slice(&body_ops);
        for o in &mut code[i + 2 + body_ops.len()..end] {
            *o = op(Oc::Nop, 0, 0, 0);
        }
        // the new jump goes to `end` like the dropped `Jmp` did
        (i + 1..end).for_each(|k| tc[k] = 0);
        target_counts(code, i + 2, end, &mut tc);
    }
}

/// Neighbouring arithmetic ops, the first one's result read only by the
/// second (see [`local_reads`]), become one pair op.
fn pairs(code: &mut [Op]) {
    let t = targets(code);
    let local = local_reads(code);
    let mut i = 0;
    while i + 1 < code.len() {
        let (x, y) = (code[i], code[i + 1]);
        let td = x.d;
        if t[i + 1] || !dead_from(code, i + 2, td, &local) || y.a == y.b {
            i += 1;
            continue;
        }
        let left = y.a == td;
        if !left && y.b != td {
            i += 1;
            continue;
        }
        let Some(p) = pair(x.o, y.o, left) else {
            i += 1;
            continue;
        };
        let c = if left { y.b } else { y.a };
        code[i] = Op { o: p, m: 0xff, l: LibFn::If, bad: false, d: y.d, a: x.a, b: x.b, c, e: 0 };
        code[i + 1] = op(Oc::Nop, 0, 0, 0);
        i += 2;
    }
}

/// `t = x * y` read only by the next op `t + u * v` (or `u * v + t`, see
/// [`local_reads`]): one
/// `Dot2` (the products are computed in either order, the sum is the same).
fn dots(code: &mut [Op]) {
    let t = targets(code);
    let local = local_reads(code);
    for i in 0..code.len().saturating_sub(1) {
        let (x, y) = (code[i], code[i + 1]);
        if x.o != Oc::Mul || t[i + 1] || !dead_from(code, i + 2, x.d, &local) || y.c != x.d {
            continue;
        }
        let o = match y.o {
            // t + u * v
            Oc::MulAddR => Op { o: Oc::Dot2, d: y.d, a: x.a, b: x.b, c: y.a, e: y.b, ..x },
            // u * v + t
            Oc::MulAddL => Op { o: Oc::Dot2, d: y.d, a: y.a, b: y.b, c: x.a, e: x.b, ..x },
            _ => continue,
        };
        if y.a == x.d || y.b == x.d {
            continue;
        }
        code[i] = o;
        code[i + 1].o = Oc::Nop;
    }
}

#[inline(always)]
fn lib_end(errno: &mut u8, checked: bool, v: f64) -> f64 {
    if v.is_finite() & (*errno == 0) {
        return v;
    }
    let (v, e) = lib_end_slow(*errno, checked, v);
    *errno = e;
    v
}

#[cold]
#[inline(never)]
fn lib_end_slow(mut errno: u8, checked: bool, v: f64) -> (f64, u8) {
    if errno == 0 && checked && !v.is_finite() {
        errno = if v.is_nan() { EDOM } else { ERANGE };
    }
    (if errno != 0 { 0.0 } else { v }, errno)
}

impl Ctx<'_> {
    /// Run the linear code of a root.
    pub(super) fn run_vm(&mut self, e: Entry) -> f64 {
        let vm = &self.prog.vm;
        if self.st.regs_id != vm.id {
            // another program's registers: reset only those this one uses (a scene's
            // function files alternate per ray; clearing all NREG was a memset per call)
            if self.st.regs.len() != NREG {
                self.st.regs.clear();
                self.st.regs.resize(NREG, 0.0);
            } else {
                self.st.regs[..vm.nregs as usize].fill(0.0);
            }
            for &(r, v) in &vm.consts {
                self.st.regs[r as usize] = v;
            }
            self.st.regs_id = vm.id;
        }
        let mut regs = std::mem::take(&mut self.st.regs);
        self.st.regs_id = 0;
        let v = match <&mut [f64; NREG]>::try_from(&mut regs[..]) {
            Ok(r) => self.load_and_exec(e, r),
            Err(_) => None,
        };
        self.st.regs = regs;
        self.st.regs_id = vm.id;
        // None: a missing or bad argument, the tree does it exactly
        v.unwrap_or_else(|| self.ev(&GLOBAL, e.root))
    }

    /// Read the channels and arguments root `e` uses into its registers and
    /// run its code (`None`: an argument is missing, or bad in checked mode).
    #[inline(always)]
    fn load_and_exec(&mut self, e: Entry, regs: &mut [f64; NREG]) -> Option<f64> {
        let vm = &self.prog.vm;
        let env = self.env;
        for l in &vm.loads[e.loads.0 as usize..e.loads.1 as usize] {
            regs[l.reg as usize & RMASK] = env.channel(l.n as usize);
        }
        if e.loads.3 > e.loads.1 {
            if self.nargs == usize::MAX {
                self.nargs = env.nargs();
            }
            let nargs = self.nargs;
            for l in &vm.loads[e.loads.1 as usize..e.loads.2 as usize] {
                regs[l.reg as usize & RMASK] = nargs as f64;
            }
            if e.maxarg > 0 && e.maxarg as usize > nargs {
                return None;
            }
            let mut fin = true;
            for l in &vm.loads[e.loads.2 as usize..e.loads.3 as usize] {
                let v = env.arg(l.n as usize);
                fin &= v.is_finite();
                regs[l.reg as usize & RMASK] = v;
            }
            if !fin & self.checked {
                return None;
            }
        }
        Some(self.exec(&vm.code, e.pc as usize, regs))
    }

    /// Run `code` from `pc`, the start of a root's code that [`valid`] accepted.
    fn exec(&mut self, code: &[Op], pc: usize, r: &mut [f64; NREG]) -> f64 {
        let Some(start) = code.get(pc) else { return 0.0 };
        let mut pc: *const Op = start;
        let checked = self.checked;
        let ep = self.epoch;
        let mut errno = self.errno;
        let rp = r.as_mut_ptr();
        loop {
            // SAFETY: a valid root's code only goes to ops of its own, and its
            // registers are below NREG (see `valid`)
            let o = unsafe { &*pc };
            pc = unsafe { pc.add(1) };
            macro_rules! R {
                ($f:ident) => {
                    *rp.add(o.$f as usize)
                };
            }
            #[allow(unused_unsafe)]
            unsafe { match o.o {
                Oc::Ret => {
                    self.errno = errno & o.m;
                    return R!(a);
                }
                Oc::VarArgK => {
                    // the value is r[b] (a present, finite argument) either way
                    let k = wide(o);
                    if self.st.slots[k].0 != ep {
                        errno = 0;
                        self.st.slots[k] = (ep, R!(b));
                    }
                }
                Oc::ClrE => errno = 0,
                Oc::Mov => R!(d) = R!(a),
                Oc::Neg => R!(d) = -R!(a),
                Oc::Add => R!(d) = R!(a) + R!(b),
                Oc::Sub => R!(d) = R!(a) - R!(b),
                Oc::Mul => R!(d) = R!(a) * R!(b),
                Oc::Div => {
                    errno &= o.m;
                    let den = R!(b);
                    R!(d) = if den == 0.0 || den.is_nan() {
                        errno = ERANGE;
                        den
                    } else {
                        R!(a) / den
                    };
                }
                Oc::DivChk => {
                    errno &= o.m;
                    let den = R!(b);
                    if den == 0.0 || den.is_nan() {
                        errno = ERANGE;
                        R!(d) = den;
                        pc = pc.add(o.a as usize);
                    }
                }
                Oc::DivNC => R!(d) = R!(a) / R!(b),
                Oc::Pow => {
                    errno &= o.m;
                    R!(d) = lib_end(&mut errno, checked, R!(a).powf(R!(b)));
                }
                Oc::Sqrt => {
                    errno &= o.m;
                    R!(d) = lib_end(&mut errno, checked, R!(a).sqrt());
                }
                Oc::Exp => {
                    errno &= o.m;
                    R!(d) = lib_end(&mut errno, checked, R!(a).exp());
                }
                Oc::Sin => {
                    errno &= o.m;
                    R!(d) = lib_end(&mut errno, checked, R!(a).sin());
                }
                Oc::Cos => {
                    errno &= o.m;
                    R!(d) = lib_end(&mut errno, checked, R!(a).cos());
                }
                Oc::Acos => {
                    errno &= o.m;
                    R!(d) = lib_end(&mut errno, checked, R!(a).acos());
                }
                Oc::Un => {
                    errno &= o.m;
                    let v = match o.l.unary() {
                        Some(u) => u(R!(a)),
                        None => 0.0,
                    };
                    R!(d) = lib_end(&mut errno, checked, v);
                }
                Oc::Wrap => {
                    errno &= o.m;
                    R!(d) = lib_end(&mut errno, checked, R!(a));
                }
                Oc::AcosBound | Oc::Bound => {
                    // bound(k1, x, k2): the resets of acos and of the outer if come before x
                    errno &= o.m;
                    let (x, k1) = (R!(a), R!(c));
                    let v = if k1 - x > 0.0 {
                        k1
                    } else {
                        errno = 0;
                        let k2 = R!(b);
                        let v = if x - k2 > 0.0 { k2 } else { x };
                        lib_end(&mut errno, checked, v)
                    };
                    let v = lib_end(&mut errno, checked, v);
                    R!(d) = if o.o == Oc::AcosBound { lib_end(&mut errno, checked, v.acos()) } else { v };
                }
                Oc::Jnp => {
                    errno &= o.m;
                    if R!(a) > 0.0 {
                    } else {
                        pc = pc.add(o.d as usize);
                    }
                }
                Oc::JnpAdd => {
                    errno &= o.m;
                    if R!(a) + R!(b) > 0.0 {
                    } else {
                        pc = pc.add(o.d as usize);
                    }
                }
                Oc::JnpSub => {
                    errno &= o.m;
                    if R!(a) - R!(b) > 0.0 {
                    } else {
                        pc = pc.add(o.d as usize);
                    }
                }
                Oc::Jp => {
                    errno &= o.m;
                    if R!(a) > 0.0 {
                        pc = pc.add(o.d as usize);
                    }
                }
                Oc::JpAdd => {
                    errno &= o.m;
                    if R!(a) + R!(b) > 0.0 {
                        pc = pc.add(o.d as usize);
                    }
                }
                Oc::JpSub => {
                    errno &= o.m;
                    if R!(a) - R!(b) > 0.0 {
                        pc = pc.add(o.d as usize);
                    }
                }
                Oc::Jmp => pc = pc.add(o.d as usize),
                Oc::MJnp => {
                    R!(e) = R!(c);
                    errno &= o.m;
                    if R!(a) > 0.0 {
                    } else {
                        pc = pc.add(o.d as usize);
                    }
                }
                Oc::MJnpAdd => {
                    R!(e) = R!(c);
                    errno &= o.m;
                    if R!(a) + R!(b) > 0.0 {
                    } else {
                        pc = pc.add(o.d as usize);
                    }
                }
                Oc::MJnpSub => {
                    R!(e) = R!(c);
                    errno &= o.m;
                    if R!(a) - R!(b) > 0.0 {
                    } else {
                        pc = pc.add(o.d as usize);
                    }
                }
                Oc::MJp => {
                    R!(e) = R!(c);
                    errno &= o.m;
                    if R!(a) > 0.0 {
                        pc = pc.add(o.d as usize);
                    }
                }
                Oc::MJpAdd => {
                    R!(e) = R!(c);
                    errno &= o.m;
                    if R!(a) + R!(b) > 0.0 {
                        pc = pc.add(o.d as usize);
                    }
                }
                Oc::MJpSub => {
                    R!(e) = R!(c);
                    errno &= o.m;
                    if R!(a) - R!(b) > 0.0 {
                        pc = pc.add(o.d as usize);
                    }
                }
                Oc::Nop => {}
                Oc::AddAddL => R!(d) = (R!(a) + R!(b)) + R!(c),
                Oc::AddAddR => R!(d) = R!(c) + (R!(a) + R!(b)),
                Oc::AddSubL => R!(d) = (R!(a) + R!(b)) - R!(c),
                Oc::AddSubR => R!(d) = R!(c) - (R!(a) + R!(b)),
                Oc::AddMulL => R!(d) = (R!(a) + R!(b)) * R!(c),
                Oc::AddMulR => R!(d) = R!(c) * (R!(a) + R!(b)),
                Oc::AddDivL => R!(d) = (R!(a) + R!(b)) / R!(c),
                Oc::AddDivR => R!(d) = R!(c) / (R!(a) + R!(b)),
                Oc::SubAddL => R!(d) = (R!(a) - R!(b)) + R!(c),
                Oc::SubAddR => R!(d) = R!(c) + (R!(a) - R!(b)),
                Oc::SubSubL => R!(d) = (R!(a) - R!(b)) - R!(c),
                Oc::SubSubR => R!(d) = R!(c) - (R!(a) - R!(b)),
                Oc::SubMulL => R!(d) = (R!(a) - R!(b)) * R!(c),
                Oc::SubMulR => R!(d) = R!(c) * (R!(a) - R!(b)),
                Oc::SubDivL => R!(d) = (R!(a) - R!(b)) / R!(c),
                Oc::SubDivR => R!(d) = R!(c) / (R!(a) - R!(b)),
                Oc::MulAddL => R!(d) = (R!(a) * R!(b)) + R!(c),
                Oc::MulAddR => R!(d) = R!(c) + (R!(a) * R!(b)),
                Oc::MulSubL => R!(d) = (R!(a) * R!(b)) - R!(c),
                Oc::MulSubR => R!(d) = R!(c) - (R!(a) * R!(b)),
                Oc::MulMulL => R!(d) = (R!(a) * R!(b)) * R!(c),
                Oc::MulMulR => R!(d) = R!(c) * (R!(a) * R!(b)),
                Oc::MulDivL => R!(d) = (R!(a) * R!(b)) / R!(c),
                Oc::MulDivR => R!(d) = R!(c) / (R!(a) * R!(b)),
                Oc::Dot2 => R!(d) = R!(a) * R!(b) + R!(c) * R!(e),
                Oc::VarChk => {
                    let k = wide(o);
                    let s = self.st.slots[k];
                    if s.0 == ep {
                        R!(d) = s.1;
                        pc = pc.add(o.b as usize);
                    } else {
                        self.st.slots[k].0 = ep;
                    }
                }
                Oc::LocChk => {
                    let s = self.st.slots[wide(o)];
                    if s.0 == ep {
                        R!(d) = s.1;
                        pc = pc.add(o.b as usize);
                    }
                }
                Oc::VarEnd | Oc::LocEnd => {
                    let v = R!(b);
                    self.st.slots[wide(o)] = (ep, v);
                    R!(d) = v;
                }
                Oc::VarRead => R!(d) = self.st.slots[wide(o)].1,
                Oc::Sel => {
                    errno &= o.m;
                    let a1 = R!(a);
                    let i = lib_fns::c_int(a1 + 0.5) as i64;
                    if a1 >= -0.5 && i >= 1 && i < o.b as i64 {
                        // the table's jump `i` (a `Jmp`, see `valid`): where it goes
                        let t = pc.add(i as usize);
                        pc = t.add(1 + (*t).d as usize);
                    } else {
                        // the result (or an error) here, then the table's jump 0
                        let (v, e) = self.sel_other(a1, o.b as u32);
                        R!(d) = v;
                        errno = e.unwrap_or(errno);
                    }
                }
                Oc::Tree => {
                    self.errno = errno;
                    R!(d) = self.tree(o);
                    errno = self.errno;
                }
            } }
        }
    }

    /// `select(a1, ...)` with `n` choices where `a1` picks none of them:
    /// the result, the new `errno` (if any).
    #[cold]
    #[inline(never)]
    fn sel_other(&mut self, a1: f64, n: u32) -> (f64, Option<u8>) {
        let i = lib_fns::c_int(a1 + 0.5) as i64;
        if a1 < -0.5 || a1.is_nan() || i >= n as i64 {
            (0.0, Some(EDOM))
        } else if i < 0 {
            self.set_fatal("Bad call to argument!");
            (0.0, None)
        } else {
            // i == 0: the number of choices
            (((n - 1) as f64), None)
        }
    }

    #[cold]
    #[inline(never)]
    fn tree(&mut self, o: &Op) -> f64 {
        self.ev(&GLOBAL, wide(o) as NodeId)
    }
}
