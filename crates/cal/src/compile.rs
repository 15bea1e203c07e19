//! Lowering of parsed definitions into a compact, constant-folded program
//! (non-recursive user functions inlined, arguments evaluated lazily like
//! Radiance does), and its allocation-free evaluator.

use crate::lib_fns::{self, LibFn, LibSet, MathMode};
use crate::parse::{Ast, Head, Names, Op};
use crate::Env;
use std::collections::HashMap;

pub(crate) type NodeId = u32;

/// Total dynamic nesting (expression levels) allowed during evaluation.
pub(crate) const DEPTH_BUDGET: u32 = 200_000;
/// Stack head-room checked before function calls and variable bodies.
const RED_ZONE: usize = 64 << 10;
/// Out-of-line calls allowed in one evaluation.
const CALL_BUDGET: u64 = 1_000_000;
/// Generous estimate of the stack used per expression level.
const FRAME_BYTES: usize = 256;
/// Size of extra stack segments allocated for deep recursion.
const STACK_SEGMENT: usize = 8 << 20;
/// Maximum static depth of one compiled body.
const MAX_NODE_DEPTH: u32 = 3_000;
/// Stop inlining once the program has this many nodes.
const NODE_BUDGET: usize = 60_000;
/// Maximum nesting of inlined calls.
const MAX_INLINE_NEST: usize = 48;
/// Maximum unrolling of a recursive function with constant arguments.
const MAX_REC_INLINE: usize = 40;
/// Maximum number of out-of-line function bodies.
const MAX_FUNCS: usize = 4_000;

#[derive(Clone, Copy, Debug)]
pub(crate) enum Node {
    Num(f64),
    /// A constant from a folded library call: still resets `errno` like the call did.
    RNum(f64),
    Chan(u32),
    /// Cached global variable: absolute slot, body.
    Var(u32, NodeId),
    /// Lazily evaluated local (inlined argument): frame-relative slot, definition.
    Local(u32, NodeId),
    /// Parameter of an out-of-line function.
    Param(u32),
    /// Argument given to [`crate::CalLibrary::eval_fn`].
    Input(u32),
    Neg(NodeId),
    Add(NodeId, NodeId),
    Sub(NodeId, NodeId),
    Mul(NodeId, NodeId),
    Div(NodeId, NodeId),
    Pow(NodeId, NodeId),
    Un(LibFn, NodeId),
    Atan2(NodeId, NodeId),
    If(NodeId, NodeId, NodeId),
    /// errno wrapper of a library call whose work was folded away.
    Wrap(NodeId),
    Select(u32, u32),
    Min(u32, u32),
    Max(u32, u32),
    Noise(LibFn, u32),
    Arg(NodeId),
    SourceCorr(NodeId, NodeId),
    SourceAngle(bool, NodeId),
    In(NodeId),
    /// Out-of-line call: function, first argument in the pool.
    Call(u32, u32),
    Fatal(u32),
}

#[derive(Clone, Debug)]
pub(crate) struct Func {
    pub body: NodeId,
    pub nparams: u32,
    pub nslots: u32,
    pub depth: u32,
    pub name: String,
}

/// A compiled program: nodes plus bodies of out-of-line functions.
#[derive(Clone, Debug, Default)]
pub(crate) struct Program {
    pub nodes: Vec<Node>,
    pub depth: Vec<u32>,
    pub pool: Vec<NodeId>,
    pub nglobal: u32,
    pub funcs: Vec<Func>,
    pub roots: Vec<NodeId>,
    pub msgs: Vec<String>,
    pub checked: bool,
    pub rt: bool,
}

pub(crate) const EDOM: u8 = 1;
pub(crate) const ERANGE: u8 = 2;

#[derive(Clone, Copy)]
enum Frame {
    Global,
    Func(u32),
}

struct Scope<'s> {
    vals: &'s [Option<NodeId>],
    fns: &'s [Option<u32>],
    frame: Frame,
    fname: &'s str,
}

#[derive(Clone, Copy)]
enum VarState {
    Done(NodeId),
}

pub(crate) struct Compiler<'a> {
    names: &'a Names,
    pub prog: Program,
    vars: HashMap<u32, VarState>,
    in_progress: HashMap<u32, (NodeId, bool)>,
    funcs: HashMap<(u32, Vec<Option<u32>>), u32>,
    inline_stack: Vec<u32>,
    msg_idx: HashMap<String, u32>,
    num_cache: HashMap<u64, NodeId>,
}

fn is_atomic(n: &Node) -> bool {
    matches!(n, Node::Num(_) | Node::Chan(_) | Node::Var(..) | Node::Local(..) | Node::Param(_) | Node::Input(_))
}

impl<'a> Compiler<'a> {
    pub(crate) fn new(names: &'a Names) -> Self {
        let prog = Program {
            checked: names.mode == MathMode::Checked,
            rt: names.libset == LibSet::Rt,
            ..Default::default()
        };
        Compiler {
            names,
            prog,
            vars: HashMap::new(),
            in_progress: HashMap::new(),
            funcs: HashMap::new(),
            inline_stack: Vec::new(),
            msg_idx: HashMap::new(),
            num_cache: HashMap::new(),
        }
    }

    fn push(&mut self, n: Node) -> Result<NodeId, String> {
        if let Node::Num(v) = n {
            if let Some(&id) = self.num_cache.get(&v.to_bits()) {
                return Ok(id);
            }
        }
        let d = 1 + match n {
            Node::Num(_) | Node::RNum(_) | Node::Chan(_) | Node::Param(_) | Node::Input(_) | Node::Fatal(_) => 0,
            Node::Var(..) => 0,
            Node::Local(_, a) | Node::Neg(a) | Node::Un(_, a) | Node::Wrap(a) | Node::Arg(a) | Node::In(a) => {
                self.dep(a)
            }
            Node::SourceAngle(_, a) => self.dep(a),
            Node::Add(a, b)
            | Node::Sub(a, b)
            | Node::Mul(a, b)
            | Node::Div(a, b)
            | Node::Pow(a, b)
            | Node::Atan2(a, b)
            | Node::SourceCorr(a, b) => self.dep(a).max(self.dep(b)),
            Node::If(a, b, c) => self.dep(a).max(self.dep(b)).max(self.dep(c)),
            Node::Select(s, n) | Node::Min(s, n) | Node::Max(s, n) => self.pool_dep(s, n),
            Node::Noise(_, s) => self.pool_dep(s, 3),
            Node::Call(f, s) => {
                let np = self.prog.funcs.get(f as usize).map(|f| f.nparams).unwrap_or(0);
                self.pool_dep(s, np)
            }
        };
        if d > MAX_NODE_DEPTH {
            return Err("expression too complex (nesting too deep)".into());
        }
        let id = self.prog.nodes.len() as NodeId;
        self.prog.nodes.push(n);
        self.prog.depth.push(d);
        if let Node::Num(v) = n {
            self.num_cache.insert(v.to_bits(), id);
        }
        Ok(id)
    }
    fn dep(&self, a: NodeId) -> u32 {
        self.prog.depth[a as usize]
    }
    fn pool_dep(&self, s: u32, n: u32) -> u32 {
        (s..s + n).map(|i| self.dep(self.prog.pool[i as usize])).max().unwrap_or(0)
    }
    fn node(&self, id: NodeId) -> Node {
        self.prog.nodes[id as usize]
    }
    fn num_of(&self, id: NodeId) -> Option<f64> {
        match self.node(id) {
            Node::Num(v) | Node::RNum(v) => Some(v),
            _ => None,
        }
    }
    fn resets(&self, id: NodeId) -> bool {
        matches!(self.node(id), Node::RNum(_))
    }
    /// A folded constant; `reset` keeps the errno reset of folded library calls.
    fn konst(&mut self, v: f64, reset: bool) -> Result<NodeId, String> {
        if reset {
            self.push(Node::RNum(v))
        } else {
            self.push(Node::Num(v))
        }
    }
    fn msg(&mut self, m: String) -> u32 {
        if let Some(&i) = self.msg_idx.get(&m) {
            return i;
        }
        let i = self.prog.msgs.len() as u32;
        self.prog.msgs.push(m.clone());
        self.msg_idx.insert(m, i);
        i
    }
    fn fatal(&mut self, m: String) -> Result<NodeId, String> {
        let i = self.msg(m);
        self.push(Node::Fatal(i))
    }
    fn alloc_slot(&mut self, frame: Frame) -> u32 {
        match frame {
            Frame::Global => {
                self.prog.nglobal += 1;
                self.prog.nglobal - 1
            }
            Frame::Func(f) => {
                let fun = &mut self.prog.funcs[f as usize];
                fun.nslots += 1;
                fun.nslots - 1
            }
        }
    }

    /// Compile a top-level expression (a root).
    pub(crate) fn root(&mut self, ast: &Ast) -> Result<NodeId, String> {
        let sc = Scope { vals: &[], fns: &[], frame: Frame::Global, fname: "" };
        let r = self.expr(ast, &sc)?;
        self.prog.roots.push(r);
        Ok(r)
    }

    /// Compile a call of a named function with `n` input arguments.
    pub(crate) fn call_root(&mut self, slot: u32, n: usize) -> Result<NodeId, String> {
        let sc = Scope { vals: &[], fns: &[], frame: Frame::Global, fname: "" };
        let args: Vec<Ast> = (0..n).map(|i| Ast::Num(f64::from_bits(0x7ff4_0000_0000_0000 | i as u64))).collect();
        // placeholder numbers replaced below by Input nodes
        let r = self.call(Head::Slot(slot), &args, &sc, true)?;
        self.prog.roots.push(r);
        Ok(r)
    }

    pub(crate) fn finish(mut self) -> Program {
        for f in 0..self.prog.funcs.len() {
            let b = self.prog.funcs[f].body;
            self.prog.funcs[f].depth = self.prog.depth.get(b as usize).copied().unwrap_or(1);
        }
        self.prog
    }

    fn expr(&mut self, ast: &Ast, sc: &Scope) -> Result<NodeId, String> {
        match ast {
            Ast::Num(v) => {
                // placeholders for call_root inputs
                let b = v.to_bits();
                if b & 0xffff_0000_0000_0000 == 0x7ff4_0000_0000_0000 && v.is_nan() {
                    return self.push(Node::Input((b & 0xffff) as u32));
                }
                self.push(Node::Num(*v))
            }
            Ast::Chan(c) => {
                let ok = if self.prog.rt { (1..=37).contains(c) } else { *c >= 1 };
                if ok {
                    self.push(Node::Chan(*c))
                } else {
                    self.fatal("illegal channel number".into())
                }
            }
            Ast::Param(i) => match sc.vals.get(*i as usize) {
                Some(Some(n)) => Ok(*n),
                _ => self.fatal(format!("{}(): too few arguments", sc.fname)),
            },
            Ast::Var(slot) => self.var(*slot),
            Ast::Neg(a) => {
                let x = self.expr(a, sc)?;
                if let Some(v) = self.num_of(x) {
                    let r = self.resets(x);
                    return self.konst(-v, r);
                }
                self.push(Node::Neg(x))
            }
            Ast::Bin(op, a, b) => {
                let x = self.expr(a, sc)?;
                let y = self.expr(b, sc)?;
                if let (Some(u), Some(v)) = (self.num_of(x), self.num_of(y)) {
                    let r = match op {
                        Op::Add => Some(u + v),
                        Op::Sub => Some(u - v),
                        Op::Mul => Some(u * v),
                        Op::Div => {
                            if v != 0.0 && !v.is_nan() {
                                Some(u / v)
                            } else {
                                None
                            }
                        }
                        Op::Pow => {
                            let r = u.powf(v);
                            if self.prog.checked && !r.is_finite() {
                                None
                            } else {
                                Some(r)
                            }
                        }
                    };
                    if let Some(r) = r {
                        let rs = *op == Op::Pow || self.resets(x) || self.resets(y);
                        return self.konst(r, rs);
                    }
                }
                let n = match op {
                    Op::Add => Node::Add(x, y),
                    Op::Sub => Node::Sub(x, y),
                    Op::Mul => Node::Mul(x, y),
                    Op::Div => Node::Div(x, y),
                    Op::Pow => Node::Pow(x, y),
                };
                self.push(n)
            }
            Ast::Call(h, args) => stacker::maybe_grow(RED_ZONE, STACK_SEGMENT, || self.call(*h, args, sc, false)),
        }
    }

    fn var(&mut self, slot: u32) -> Result<NodeId, String> {
        if let Some(VarState::Done(n)) = self.vars.get(&slot) {
            return Ok(*n);
        }
        if let Some((n, used)) = self.in_progress.get_mut(&slot) {
            *used = true;
            return Ok(*n);
        }
        let s = &self.names.slots[slot as usize];
        let def = match &s.def {
            Some(d) if d.params.is_none() => d.clone(),
            _ => return self.fatal(format!("{}: undefined variable", s.name)),
        };
        let k = self.alloc_slot(Frame::Global);
        // placeholder body patched after compilation
        let id = self.prog.nodes.len() as NodeId;
        self.prog.nodes.push(Node::Var(k, 0));
        self.prog.depth.push(1);
        self.in_progress.insert(slot, (id, false));
        let sc = Scope { vals: &[], fns: &[], frame: Frame::Global, fname: "" };
        let body = self.expr(&def.body, &sc);
        let (_, used) = self.in_progress.remove(&slot).unwrap_or((id, true));
        let body = body?;
        let bn = self.node(body);
        let result = if is_atomic(&bn) && !used {
            body
        } else {
            self.prog.nodes[id as usize] = Node::Var(k, body);
            self.prog.depth[id as usize] = 1 + self.dep(body);
            id
        };
        self.vars.insert(slot, VarState::Done(result));
        Ok(result)
    }

    fn call(&mut self, head: Head, args: &[Ast], sc: &Scope, inputs: bool) -> Result<NodeId, String> {
        let slot = match head {
            Head::Slot(s) => s,
            Head::Param(i) => match sc.fns.get(i as usize) {
                Some(Some(s)) => *s,
                _ => return self.fatal(format!("{}(): argument not a function", sc.fname)),
            },
        };
        let s = &self.names.slots[slot as usize];
        if let Some(def) = s.def.clone() {
            if def.params.is_some() {
                return self.user_call(slot, &def, args, sc, inputs);
            }
        }
        match s.lib {
            Some(lib) => self.lib_call(lib, args, sc),
            None => {
                let m = format!("{}(): undefined function", s.name);
                self.fatal(m)
            }
        }
    }

    fn user_call(
        &mut self,
        slot: u32,
        def: &crate::parse::Def,
        args: &[Ast],
        sc: &Scope,
        _inputs: bool,
    ) -> Result<NodeId, String> {
        let np = def.params.as_ref().map(|p| p.len()).unwrap_or(0);
        let name = self.names.slots[slot as usize].name.clone();
        // function-valued parameter bindings
        let mut fns: Vec<Option<u32>> = vec![None; np];
        for i in 0..np.min(args.len()) {
            if def.fn_used[i] {
                fns[i] = match &args[i] {
                    Ast::Var(s) => Some(*s),
                    Ast::Param(j) => sc.fns.get(*j as usize).copied().flatten(),
                    _ => None,
                };
            }
        }
        // compile value arguments in the caller's scope
        let mut argn: Vec<Option<NodeId>> = vec![None; np];
        let mut any_const = false;
        for i in 0..np.min(args.len()) {
            if def.val_used[i] {
                let n = self.expr(&args[i], sc)?;
                any_const |= self.num_of(n).is_some();
                argn[i] = Some(n);
            }
        }
        let rec = self.inline_stack.iter().filter(|&&s| s == slot).count();
        let inline = self.prog.nodes.len() < NODE_BUDGET
            && self.inline_stack.len() < MAX_INLINE_NEST
            && (rec == 0 || (any_const && rec < MAX_REC_INLINE));
        if inline {
            let mut vals: Vec<Option<NodeId>> = vec![None; np];
            for i in 0..np {
                if let Some(n) = argn[i] {
                    let nd = self.node(n);
                    vals[i] = Some(if is_atomic(&nd) {
                        n
                    } else {
                        let k = self.alloc_slot(sc.frame);
                        self.push(Node::Local(k, n))?
                    });
                }
            }
            self.inline_stack.push(slot);
            let isc = Scope { vals: &vals, fns: &fns, frame: sc.frame, fname: &name };
            let r = self.expr(&def.body, &isc);
            self.inline_stack.pop();
            return r;
        }
        // out-of-line
        let key_fns: Vec<Option<u32>> =
            (0..np).map(|i| if def.fn_used[i] { fns[i] } else { None }).collect();
        let key = (slot, key_fns.clone());
        let fid = match self.funcs.get(&key) {
            Some(&f) => f,
            None => {
                if self.prog.funcs.len() >= MAX_FUNCS {
                    return Err("too many function specializations".into());
                }
                let fid = self.prog.funcs.len() as u32;
                self.prog.funcs.push(Func { body: 0, nparams: np as u32, nslots: np as u32, depth: 1, name: name.clone() });
                self.funcs.insert(key, fid);
                let mut vals = Vec::with_capacity(np);
                for i in 0..np {
                    vals.push(Some(self.push(Node::Param(i as u32))?));
                }
                let saved = std::mem::take(&mut self.inline_stack);
                let fsc = Scope { vals: &vals, fns: &key_fns, frame: Frame::Func(fid), fname: &name };
                let body = self.expr(&def.body, &fsc);
                self.inline_stack = saved;
                let body = body?;
                self.prog.funcs[fid as usize].body = body;
                self.prog.funcs[fid as usize].depth = self.dep(body);
                fid
            }
        };
        let mut pool_args = Vec::with_capacity(np);
        for (i, a) in argn.iter().enumerate() {
            pool_args.push(match a {
                Some(n) => *n,
                None if i < args.len() => self.push(Node::Num(0.0))?,
                None => self.fatal(format!("{name}(): too few arguments"))?,
            });
        }
        let start = self.prog.pool.len() as u32;
        self.prog.pool.extend(pool_args);
        self.push(Node::Call(fid, start))
    }

    fn lib_call(&mut self, lib: LibFn, args: &[Ast], sc: &Scope) -> Result<NodeId, String> {
        use LibFn::*;
        let nm = lib.name();
        let arg = |c: &mut Self, i: usize| -> Result<NodeId, String> {
            match args.get(i) {
                Some(a) => c.expr(a, sc),
                None => c.fatal(format!("{nm}(): too few arguments")),
            }
        };
        match lib {
            If => {
                let c = arg(self, 0)?;
                if let Some(cv) = self.num_of(c) {
                    let b = if cv > 0.0 { arg(self, 1)? } else { arg(self, 2)? };
                    if let Some(bv) = self.num_of(b) {
                        if !self.prog.checked || bv.is_finite() {
                            return self.konst(bv, true);
                        }
                    }
                    return self.push(Node::Wrap(b));
                }
                let a = arg(self, 1)?;
                let b = arg(self, 2)?;
                self.push(Node::If(c, a, b))
            }
            Select | Min | Max => {
                let mut ns = Vec::with_capacity(args.len().max(1));
                for i in 0..args.len().max(1) {
                    ns.push(arg(self, i)?);
                }
                let vals: Option<Vec<f64>> = ns.iter().map(|&n| self.num_of(n)).collect();
                if let Some(v) = vals {
                    if let Ok(r) = lib_fns::eval_const(lib, &v, self.names.mode) {
                        return self.konst(r, true);
                    }
                }
                let start = self.prog.pool.len() as u32;
                let n = ns.len() as u32;
                self.prog.pool.extend(ns);
                self.push(match lib {
                    Select => Node::Select(start, n),
                    Min => Node::Min(start, n),
                    _ => Node::Max(start, n),
                })
            }
            Atan2 => {
                let a = arg(self, 0)?;
                let b = arg(self, 1)?;
                if let (Some(x), Some(y)) = (self.num_of(a), self.num_of(b)) {
                    if let Ok(r) = lib_fns::eval_const(lib, &[x, y], self.names.mode) {
                        return self.konst(r, true);
                    }
                }
                self.push(Node::Atan2(a, b))
            }
            Noise3 | Noise3x | Noise3y | Noise3z | Fnoise3 => {
                let ns = [arg(self, 0)?, arg(self, 1)?, arg(self, 2)?];
                let vals: Option<Vec<f64>> = ns.iter().map(|&n| self.num_of(n)).collect();
                if let Some(v) = vals {
                    if let Ok(r) = lib_fns::eval_const(lib, &v, self.names.mode) {
                        return self.konst(r, true);
                    }
                }
                let start = self.prog.pool.len() as u32;
                self.prog.pool.extend(ns);
                self.push(Node::Noise(lib, start))
            }
            Arg => {
                let a = arg(self, 0)?;
                self.push(Node::Arg(a))
            }
            In => {
                let a = arg(self, 0)?;
                self.push(Node::In(a))
            }
            SourceCorr => {
                let a = arg(self, 0)?;
                let b = arg(self, 1)?;
                self.push(Node::SourceCorr(a, b))
            }
            SourceTheta | SourcePhi => {
                let a = if lib == SourcePhi { arg(self, 0)? } else { self.push(Node::Num(0.0))? };
                self.push(Node::SourceAngle(lib == SourcePhi, a))
            }
            _ => {
                let a = arg(self, 0)?;
                if let Some(x) = self.num_of(a) {
                    if let Ok(r) = lib_fns::eval_const(lib, &[x], self.names.mode) {
                        return self.konst(r, true);
                    }
                }
                self.push(Node::Un(lib, a))
            }
        }
    }
}

// ---------------------------------------------------------------- evaluation

/// Reusable evaluation storage (variable caches and call frames).
#[derive(Default, Debug)]
pub(crate) struct EvalState {
    vals: Vec<f64>,
    marks: Vec<u32>,
    epoch: u32,
}

impl EvalState {
    /// Start a new evaluation (all cached variables become stale).
    pub(crate) fn begin(&mut self, prog: &Program) {
        self.epoch = self.epoch.wrapping_add(1);
        if self.epoch == 0 {
            self.marks.iter_mut().for_each(|m| *m = 0);
            self.epoch = 1;
        }
        let n = prog.nglobal as usize;
        self.vals.truncate(n);
        self.marks.truncate(n);
        if self.vals.len() < n {
            self.vals.resize(n, 0.0);
            self.marks.resize(n, 0);
        }
    }
}

#[derive(Clone, Copy)]
struct FrameRef<'f> {
    parent: Option<&'f FrameRef<'f>>,
    args: &'f [NodeId],
    base: usize,
}

const GLOBAL: FrameRef<'static> = FrameRef { parent: None, args: &[], base: 0 };

/// Outcome flags of an evaluation.
pub(crate) struct Outcome {
    pub errno: u8,
    pub fatal: Option<String>,
}

pub(crate) struct Ctx<'a> {
    prog: &'a Program,
    env: &'a dyn Env,
    inputs: &'a [f64],
    st: &'a mut EvalState,
    pub errno: u8,
    fatal: u32,
    fatal_msg: Option<String>,
    depth: u32,
    calls: u64,
}

impl<'a> Ctx<'a> {
    pub(crate) fn new(prog: &'a Program, env: &'a dyn Env, inputs: &'a [f64], st: &'a mut EvalState) -> Self {
        Ctx { prog, env, inputs, st, errno: 0, fatal: 0, fatal_msg: None, depth: 0, calls: 0 }
    }

    pub(crate) fn root(&mut self, r: NodeId) -> f64 {
        let d = self.prog.depth.get(r as usize).copied().unwrap_or(0);
        self.depth = d;
        // static depth bounds the stack needed by this root (variables included)
        let need = (d as usize) * FRAME_BYTES + RED_ZONE;
        if d < 2000 {
            return self.ev(&GLOBAL, r);
        }
        stacker::maybe_grow(need, need.max(STACK_SEGMENT), || self.ev(&GLOBAL, r))
    }

    pub(crate) fn outcome(&self) -> Outcome {
        let fatal = if self.fatal != 0 {
            Some(self.prog.msgs.get(self.fatal as usize - 1).cloned().unwrap_or_default())
        } else {
            self.fatal_msg.clone()
        };
        Outcome { errno: self.errno, fatal }
    }

    fn set_fatal(&mut self, m: &str) {
        if self.fatal == 0 && self.fatal_msg.is_none() {
            self.fatal_msg = Some(m.to_string());
        }
    }

    #[inline]
    fn lib_end(&mut self, v: f64) -> f64 {
        if self.errno == 0 && self.prog.checked && !v.is_finite() {
            self.errno = if v.is_nan() { EDOM } else { ERANGE };
        }
        if self.errno != 0 {
            0.0
        } else {
            v
        }
    }

    fn ev(&mut self, f: &FrameRef, id: NodeId) -> f64 {
        let prog = self.prog;
        match prog.nodes[id as usize] {
            Node::Num(v) => v,
            Node::RNum(v) => {
                self.errno = 0;
                v
            }
            Node::Chan(c) => self.env.channel(c as usize),
            Node::Var(k, body) => {
                let k = k as usize;
                if self.st.marks[k] == self.st.epoch {
                    return self.st.vals[k];
                }
                self.st.marks[k] = self.st.epoch;
                let v = self.ev(&GLOBAL, body);
                self.st.vals[k] = v;
                v
            }
            Node::Local(k, def) => {
                let k = f.base + k as usize;
                if self.st.marks[k] == self.st.epoch {
                    return self.st.vals[k];
                }
                let v = self.ev(f, def);
                self.st.vals[k] = v;
                self.st.marks[k] = self.st.epoch;
                v
            }
            Node::Param(i) => {
                let k = f.base + i as usize;
                if self.st.marks[k] == self.st.epoch {
                    return self.st.vals[k];
                }
                let a = f.args[i as usize];
                let v = match f.parent {
                    Some(p) => self.ev(p, a),
                    None => self.ev(&GLOBAL, a),
                };
                self.st.vals[k] = v;
                self.st.marks[k] = self.st.epoch;
                v
            }
            Node::Input(i) => self.inputs.get(i as usize).copied().unwrap_or(0.0),
            Node::Neg(a) => -self.ev(f, a),
            Node::Add(a, b) => self.ev(f, a) + self.ev(f, b),
            Node::Sub(a, b) => self.ev(f, a) - self.ev(f, b),
            Node::Mul(a, b) => self.ev(f, a) * self.ev(f, b),
            Node::Div(a, b) => {
                // Radiance 6.0a (as built, fast-math): a zero or NaN denominator
                // is a division by zero, and the denominator itself (0, -0 or
                // NaN) is returned.
                let den = self.ev(f, b);
                if den == 0.0 || den.is_nan() {
                    self.errno = ERANGE;
                    return den;
                }
                self.ev(f, a) / den
            }
            Node::Pow(a, b) => {
                // C evaluates pow()'s arguments right to left here
                self.errno = 0;
                let y = self.ev(f, b);
                let x = self.ev(f, a);
                let d = x.powf(y);
                self.lib_end(d)
            }
            Node::Un(lib, a) => {
                self.errno = 0;
                let x = self.ev(f, a);
                let r = match lib {
                    LibFn::Sqrt => x.sqrt(),
                    LibFn::Exp => x.exp(),
                    LibFn::Sin => x.sin(),
                    LibFn::Cos => x.cos(),
                    LibFn::Acos => x.acos(),
                    LibFn::Floor => x.floor(),
                    _ => match lib.unary() {
                        Some(u) => u(x),
                        None => 0.0,
                    },
                };
                self.lib_end(r)
            }
            _ => self.ev_rare(f, id),
        }
    }

    #[inline(never)]
    fn ev_rare(&mut self, f: &FrameRef, id: NodeId) -> f64 {
        let prog = self.prog;
        match prog.nodes[id as usize] {
            Node::Atan2(a, b) => {
                self.errno = 0;
                let x = self.ev(f, b);
                let y = self.ev(f, a);
                self.lib_end(y.atan2(x))
            }
            Node::If(c, a, b) => {
                self.errno = 0;
                let v = if self.ev(f, c) > 0.0 { self.ev(f, a) } else { self.ev(f, b) };
                self.lib_end(v)
            }
            Node::Wrap(a) => {
                self.errno = 0;
                let v = self.ev(f, a);
                self.lib_end(v)
            }
            Node::Select(s, n) => {
                self.errno = 0;
                let args = &prog.pool[s as usize..(s + n) as usize];
                let a1 = self.ev(f, args[0]);
                let i = lib_fns::c_int(a1 + 0.5) as i64;
                let v = if a1 < -0.5 || a1.is_nan() || i >= n as i64 {
                    self.errno = EDOM;
                    0.0
                } else if i < 0 {
                    self.set_fatal("Bad call to argument!");
                    0.0
                } else if i == 0 {
                    (n - 1) as f64
                } else {
                    self.ev(f, args[i as usize])
                };
                self.lib_end(v)
            }
            Node::Min(s, n) | Node::Max(s, n) => {
                self.errno = 0;
                let is_max = matches!(prog.nodes[id as usize], Node::Max(..));
                let args = &prog.pool[s as usize..(s + n) as usize];
                let mut m = self.ev(f, args[0]);
                for &a in args[1..].iter().rev() {
                    let v = self.ev(f, a);
                    m = lib_fns::minmax_step(is_max, m, v);
                }
                self.lib_end(m)
            }
            Node::Noise(lib, s) => {
                self.errno = 0;
                let args = &prog.pool[s as usize..s as usize + 3];
                let x = self.ev(f, args[0]);
                let y = self.ev(f, args[1]);
                let z = self.ev(f, args[2]);
                let v = lib_fns::noise_value(lib, x, y, z);
                self.lib_end(v)
            }
            Node::Arg(a) => {
                self.errno = 0;
                let n = lib_fns::c_int(self.ev(f, a) + 0.5) as i64;
                let na = self.env.nargs();
                let v = if n < 1 {
                    na as f64
                } else if n as usize > na {
                    self.set_fatal(&format!("missing real argument {n}"));
                    0.0
                } else {
                    self.env.arg(n as usize)
                };
                self.lib_end(v)
            }
            Node::In(a) => {
                self.errno = 0;
                let n = lib_fns::c_int(self.ev(f, a) + 0.5) as i64;
                let v = if n == 0 {
                    self.env.nargs() as f64
                } else if n < 0 {
                    self.set_fatal("illegal channel number");
                    0.0
                } else {
                    self.env.channel(n as usize)
                };
                self.lib_end(v)
            }
            Node::SourceCorr(a, b) => {
                self.errno = 0;
                let v = self.source_corr(f, a, b);
                self.lib_end(v)
            }
            Node::SourceAngle(phi, a) => {
                self.errno = 0;
                let v = self.source_angle(f, phi, a);
                self.lib_end(v)
            }
            Node::Call(fid, start) => {
                let fun = &prog.funcs[fid as usize];
                let charge = fun.depth + prog.depth[id as usize];
                self.calls += 1;
                if self.calls > CALL_BUDGET {
                    self.set_fatal(&format!("{}(): too many calls (runaway recursion?)", fun.name));
                    return 0.0;
                }
                if self.depth + charge > DEPTH_BUDGET {
                    self.set_fatal(&format!("{}(): recursion too deep", fun.name));
                    return 0.0;
                }
                self.depth += charge;
                let base = self.st.vals.len();
                let ns = fun.nslots as usize;
                self.st.vals.resize(base + ns, 0.0);
                self.st.marks.resize(base + ns, 0);
                let args = &prog.pool[start as usize..(start + fun.nparams) as usize];
                let child = FrameRef { parent: Some(f), args, base };
                let need = charge as usize * FRAME_BYTES + RED_ZONE;
                let v = stacker::maybe_grow(need, need.max(STACK_SEGMENT), || self.ev(&child, fun.body));
                self.st.vals.truncate(base);
                self.st.marks.truncate(base);
                self.depth -= charge;
                v
            }
            Node::Fatal(m) => {
                if self.fatal == 0 && self.fatal_msg.is_none() {
                    self.fatal = m + 1;
                }
                0.0
            }
            _ => self.ev(f, id),
        }
    }

    #[cold]
    #[inline(never)]
    fn source_corr(&mut self, f: &FrameRef, a: NodeId, b: NodeId) -> f64 {
        let env = self.env;
        let nr = env.nargs();
        let rarg = |i: usize| env.arg(i);
        let mut adj = self.ev(f, a);
        if nr > 1 {
            adj *= rarg(1);
        }
        if adj <= 0.0 {
            return 0.0;
        }
        let kind = lib_fns::c_int(self.ev(f, b) + 0.5);
        let (dx, dy, dz) = (env.channel(1), env.channel(2), env.channel(3));
        match kind {
            0 => adj,
            1 => adj / env.channel(11),
            2 => {
                if nr < 4 {
                    self.set_fatal("missing real argument(s)");
                    return 0.0;
                }
                adj / (dx.abs() * rarg(3) * rarg(4) + dy.abs() * rarg(2) * rarg(4) + dz.abs() * rarg(2) * rarg(3))
            }
            3 => {
                if nr < 4 {
                    self.set_fatal("missing real argument(s)");
                    return 0.0;
                }
                let ts = env.channel(25);
                let (px, py, pz) = (env.channel(7), env.channel(8), env.channel(9));
                let mut d = (px - dx * ts).abs() - rarg(2) * 0.5;
                let mut den = d * rarg(3) * rarg(4) * ((d > 0.0) as i32 as f64);
                d = (py - dy * ts).abs() - rarg(3) * 0.5;
                den += d * rarg(2) * rarg(4) * ((d > 0.0) as i32 as f64);
                d = (pz - dz * ts).abs() - rarg(4) * 0.5;
                den += d * rarg(2) * rarg(3) * ((d > 0.0) as i32 as f64);
                adj * ts / den
            }
            4 => {
                if nr < 3 {
                    self.set_fatal("missing real argument(s)");
                    return 0.0;
                }
                let mut d = dz;
                if d >= 1.0 {
                    d = 1.0 - 1e-7;
                }
                let den = rarg(2) * rarg(3) * (1.0 - d * d).sqrt()
                    + 0.25 * std::f64::consts::PI * rarg(2) * rarg(2) * d.abs();
                adj / den
            }
            _ => {
                self.set_fatal("illegal second argument to source_corr()");
                0.0
            }
        }
    }

    #[cold]
    #[inline(never)]
    fn source_angle(&mut self, f: &FrameRef, phi: bool, a: NodeId) -> f64 {
        let env = self.env;
        if !phi {
            let dz = env.channel(3);
            if dz >= 1.0 {
                return 0.0;
            }
            if dz <= -1.0 {
                return 180.0;
            }
            return 180.0 / std::f64::consts::PI * dz.acos();
        }
        let mut angle = 180.0 / std::f64::consts::PI * (-env.channel(2)).atan2(-env.channel(1));
        if angle < 0.0 {
            angle += 360.0;
        }
        match lib_fns::c_int(self.ev(f, a) + 0.5) {
            90 => {
                if angle >= 180.0 {
                    angle -= 180.0;
                }
                if angle < 90.0 {
                    angle
                } else {
                    180.0 - angle
                }
            }
            180 => {
                if angle < 180.0 {
                    angle
                } else {
                    360.0 - angle
                }
            }
            360 => angle,
            _ => {
                self.set_fatal("bad argument to source_phi()");
                0.0
            }
        }
    }
}
