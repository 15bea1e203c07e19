//! Lowering of parsed definitions into a compact, constant-folded program
//! (non-recursive user functions inlined, arguments evaluated lazily like
//! Radiance does), and its allocation-free evaluator.

use crate::lib_fns::{self, LibFn, LibSet, MathMode};
use crate::parse::{Ast, Head, Names, Op};
use crate::Env;
use std::collections::HashMap;

pub(crate) mod vm;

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
    /// Evaluation form of `nodes` (see [`lower`]).
    pub code: Vec<E>,
    /// `code` with a handler per node (see [`Inst`]).
    pub insts: Vec<Inst>,
    /// Linear code of the roots (see [`vm`]); empty in the reference form.
    pub vm: vm::Vm,
}

impl Program {
    /// (Re)build the evaluation form (`opt` off: unoptimised reference form).
    pub(crate) fn set_code(&mut self, opt: bool) {
        self.code = lower(self, opt);
        self.insts = self.code.iter().enumerate().map(|(i, e)| inst(i as NodeId, e, &self.code, opt)).collect();
        self.vm = if opt {
            let code = &self.code;
            vm::build(code, &self.pool, &self.roots, &self.depth, &|id| bound_of(code, id))
        } else {
            vm::Vm::default()
        };
    }
}

impl Program {
    /// The nodes evaluation of `n` visits directly: none for constants,
    /// channels, parameters, inputs, cached variables and locals (their bodies
    /// run behind a cache), a call's arguments (not the called body). `None`:
    /// an argument list outside the pool.
    pub(crate) fn operands(&self, n: Node) -> Option<Vec<NodeId>> {
        let pool = |s: u32, k: u32| self.pool.get(s as usize..(s + k) as usize).map(|p| p.to_vec());
        Some(match n {
            Node::Num(_) | Node::RNum(_) | Node::Chan(_) | Node::Param(_) | Node::Input(_) | Node::Fatal(_) | Node::Var(..) | Node::Local(..) => vec![],
            Node::Neg(a) | Node::Un(_, a) | Node::Wrap(a) | Node::Arg(a) | Node::In(a) | Node::SourceAngle(_, a) => vec![a],
            Node::Add(a, b) | Node::Sub(a, b) | Node::Mul(a, b) | Node::Div(a, b) | Node::Pow(a, b) | Node::Atan2(a, b) | Node::SourceCorr(a, b) => vec![a, b],
            Node::If(a, b, c) => vec![a, b, c],
            Node::Select(s, k) | Node::Min(s, k) | Node::Max(s, k) => pool(s, k)?,
            Node::Noise(_, s) => pool(s, 3)?,
            Node::Call(f, s) => pool(s, self.funcs.get(f as usize).map(|f| f.nparams).unwrap_or(0))?,
        })
    }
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
        self.prog.set_code(true);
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
                // the body starts with itself on the stack: a self-call with non-constant
                // arguments stays a call (inlining one level into each of its call sites
                // only multiplies the code, and the GPU generator's loop for tail
                // recursion needs the self-calls)
                let saved = std::mem::replace(&mut self.inline_stack, vec![slot]);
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

// ---------------------------------------------------------------- lowering

/// Evaluation form of a node, at the same index as in [`Program::nodes`]:
/// cached variables and inlined arguments that are evaluated at most once per
/// evaluation are replaced by (a copy of) their body, and common shapes with
/// constant operands are specialised. Evaluation order, values and `errno`
/// effects are exactly those of the [`Node`] tree.
#[derive(Clone, Copy, Debug)]
pub(crate) enum E {
    Num(f64),
    RNum(f64),
    Chan(u32),
    Var(u32, NodeId),
    Local(u32, NodeId),
    Param(u32),
    Input(u32),
    /// `arg(k)` with a constant argument, already converted like `c_int(k + .5)`.
    ArgK(i32),
    Neg(NodeId),
    Add(NodeId, NodeId),
    /// `a + k`
    AddK(NodeId, f64),
    /// `k + b`
    KAdd(f64, NodeId),
    Sub(NodeId, NodeId),
    SubK(NodeId, f64),
    KSub(f64, NodeId),
    Mul(NodeId, NodeId),
    MulK(NodeId, f64),
    KMul(f64, NodeId),
    /// `$c * b`
    CMul(u32, NodeId),
    Div(NodeId, NodeId),
    /// `a / k` with `k` neither zero nor NaN.
    DivK(NodeId, f64),
    Pow(NodeId, NodeId),
    /// `a ^ k`
    PowK(NodeId, f64),
    Un(LibFn, NodeId),
    If(NodeId, NodeId, NodeId),
    Atan2(NodeId, NodeId),
    Wrap(NodeId),
    Select(u32, u32),
    Min(u32, u32),
    Max(u32, u32),
    Noise(LibFn, u32),
    Arg(NodeId),
    SourceCorr(NodeId, NodeId),
    SourceAngle(bool, NodeId),
    In(NodeId),
    Call(u32, u32),
    Fatal(u32),
}

/// Upper bound (0, 1 or 2 = many) of how often each node can be evaluated in
/// one evaluation of all roots.
fn multiplicity(prog: &Program) -> Vec<u8> {
    let mut m = vec![0u8; prog.nodes.len()];
    let mut work: Vec<(NodeId, u8)> = prog.roots.iter().map(|&r| (r, 1)).collect();
    while let Some((id, add)) = work.pop() {
        let Some(&old) = m.get(id as usize) else { continue };
        let new = (old + add).min(2);
        if new == old {
            continue;
        }
        m[id as usize] = new;
        let delta = new - old;
        match prog.nodes[id as usize] {
            // the body of a cached global runs at most once per evaluation
            Node::Var(_, body) => {
                if old == 0 {
                    work.push((body, 1));
                }
            }
            // frame-local caches: conservatively as often as the reference
            Node::Local(_, a) => work.push((a, delta)),
            // anything below an out-of-line call may run many times
            Node::Call(f, s) => {
                if let Some(fun) = prog.funcs.get(f as usize) {
                    let args = prog.operands(Node::Call(f, s)).unwrap_or_default();
                    work.extend(args.into_iter().map(|a| (a, 2)));
                    work.push((fun.body, 2));
                }
            }
            n => work.extend(prog.operands(n).unwrap_or_default().into_iter().map(|a| (a, delta))),
        }
    }
    m
}

/// Build [`Program::code`] from [`Program::nodes`]; `opt` off gives the plain
/// one-to-one form (the reference the optimised form is tested against).
pub(crate) fn lower(prog: &Program, opt: bool) -> Vec<E> {
    let m = if opt { multiplicity(prog) } else { vec![2; prog.nodes.len()] };
    let n = prog.nodes.len();
    // follow single-use caches to the node that does the work
    let resolve = |mut id: NodeId| -> NodeId {
        for _ in 0..n {
            match prog.nodes.get(id as usize) {
                Some(Node::Var(_, b)) | Some(Node::Local(_, b)) if m[id as usize] <= 1 => id = *b,
                _ => break,
            }
        }
        id
    };
    let num = |id: NodeId| match prog.nodes.get(resolve(id) as usize) {
        Some(Node::Num(v)) if opt => Some(*v),
        _ => None,
    };
    let chan = |id: NodeId| match prog.nodes.get(resolve(id) as usize) {
        Some(Node::Chan(c)) if opt => Some(*c),
        _ => None,
    };
    let mut code = Vec::with_capacity(n);
    for id in 0..n as NodeId {
        let r = resolve(id);
        let e = match prog.nodes[r as usize] {
            Node::Num(v) => E::Num(v),
            Node::RNum(v) => E::RNum(v),
            Node::Chan(c) => E::Chan(c),
            Node::Var(k, b) => E::Var(k, resolve(b)),
            Node::Local(k, b) => E::Local(k, resolve(b)),
            Node::Param(i) => E::Param(i),
            Node::Input(i) => E::Input(i),
            Node::Neg(a) => E::Neg(resolve(a)),
            Node::Add(a, b) => match (num(a), num(b)) {
                (_, Some(k)) => E::AddK(resolve(a), k),
                (Some(k), _) => E::KAdd(k, resolve(b)),
                _ => E::Add(resolve(a), resolve(b)),
            },
            Node::Sub(a, b) => match (num(a), num(b)) {
                (_, Some(k)) => E::SubK(resolve(a), k),
                (Some(k), _) => E::KSub(k, resolve(b)),
                _ => E::Sub(resolve(a), resolve(b)),
            },
            Node::Mul(a, b) => match (num(a), num(b), chan(a)) {
                (_, Some(k), _) => E::MulK(resolve(a), k),
                (Some(k), _, _) => E::KMul(k, resolve(b)),
                (_, _, Some(c)) => E::CMul(c, resolve(b)),
                _ => E::Mul(resolve(a), resolve(b)),
            },
            Node::Div(a, b) => match num(b) {
                Some(k) if k != 0.0 && !k.is_nan() => E::DivK(resolve(a), k),
                _ => E::Div(resolve(a), resolve(b)),
            },
            Node::Pow(a, b) => match num(b) {
                Some(k) => E::PowK(resolve(a), k),
                _ => E::Pow(resolve(a), resolve(b)),
            },
            Node::Un(l, a) => E::Un(l, resolve(a)),
            Node::Atan2(a, b) => E::Atan2(resolve(a), resolve(b)),
            Node::If(a, b, c) => E::If(resolve(a), resolve(b), resolve(c)),
            Node::Wrap(a) => E::Wrap(resolve(a)),
            Node::Select(s, k) => E::Select(s, k),
            Node::Min(s, k) => E::Min(s, k),
            Node::Max(s, k) => E::Max(s, k),
            Node::Noise(l, s) => E::Noise(l, s),
            Node::Arg(a) => match prog.nodes.get(resolve(a) as usize).filter(|_| opt) {
                // evaluating the constant has no effect (an RNum's errno reset
                // is redone by arg() itself)
                Some(Node::Num(v)) | Some(Node::RNum(v)) => E::ArgK(lib_fns::c_int(*v + 0.5)),
                _ => E::Arg(resolve(a)),
            },
            Node::SourceCorr(a, b) => E::SourceCorr(resolve(a), resolve(b)),
            Node::SourceAngle(p, a) => E::SourceAngle(p, resolve(a)),
            Node::In(a) => E::In(resolve(a)),
            Node::Call(f, s) => E::Call(f, s),
            Node::Fatal(i) => E::Fatal(i),
        };
        code.push(e);
    }
    code
}

/// A node as the evaluator dispatches it: a handler and its operands
/// (child node ids `a`, `b`, `c`, constant `k`, library function `l`).
/// Each handler is a small function, so a node costs one indirect call.
#[derive(Clone, Copy)]
pub(crate) struct Inst {
    h: Handler,
    k: f64,
    k2: f64,
    a: u32,
    b: u32,
    c: u32,
    l: LibFn,
}

pub(crate) type Handler = fn(&mut Ctx<'_>, &FrameRef<'_>, &Inst) -> f64;

impl std::fmt::Debug for Inst {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Inst({:?}, {:?}, {}, {}, {}, {:?})", self.k, self.k2, self.a, self.b, self.c, self.l)
    }
}

/// How a handler gets an operand: a node (a call), a constant (the `k`/`k2`
/// field), a channel, a constant `arg(n)` (errno reset and check included) or
/// a cached global (a hit without a call).
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Kd {
    N,
    K,
    C,
    A,
    V,
    L,
}

trait Opnd {
    fn get(cx: &mut Ctx<'_>, f: &FrameRef<'_>, x: u32, k: f64) -> f64;
}
struct ON;
struct OK;
struct OC;
struct OA;
struct OV;
struct OL;
impl Opnd for OL {
    /// `x` is a node with handler `h_local` (frame-relative slot in `a`).
    #[inline(always)]
    fn get(cx: &mut Ctx<'_>, f: &FrameRef<'_>, x: u32, _: f64) -> f64 {
        let insts = cx.insts;
        let m = &insts[x as usize];
        let s = cx.st.slots[f.base + m.a as usize];
        if s.0 == cx.epoch {
            return s.1;
        }
        (m.h)(cx, f, m)
    }
}
impl Opnd for ON {
    #[inline(always)]
    fn get(cx: &mut Ctx<'_>, f: &FrameRef<'_>, x: u32, _: f64) -> f64 {
        cx.ev(f, x)
    }
}
impl Opnd for OK {
    #[inline(always)]
    fn get(_: &mut Ctx<'_>, _: &FrameRef<'_>, _: u32, k: f64) -> f64 {
        k
    }
}
impl Opnd for OC {
    #[inline(always)]
    fn get(cx: &mut Ctx<'_>, _: &FrameRef<'_>, x: u32, _: f64) -> f64 {
        cx.env.channel(x as usize)
    }
}
impl Opnd for OA {
    #[inline(always)]
    fn get(cx: &mut Ctx<'_>, _: &FrameRef<'_>, x: u32, _: f64) -> f64 {
        cx.errno = 0;
        let v = cx.arg_value(x as i32 as i64);
        cx.lib_end(v)
    }
}
impl Opnd for OV {
    /// `x` is a node with handler `h_var` or `h_var_argk` (slot in `a`).
    #[inline(always)]
    fn get(cx: &mut Ctx<'_>, f: &FrameRef<'_>, x: u32, _: f64) -> f64 {
        let insts = cx.insts;
        let m = &insts[x as usize];
        let s = cx.st.slots[m.a as usize];
        if s.0 == cx.epoch {
            return s.1;
        }
        (m.h)(cx, f, m)
    }
}

/// Operand kind of (resolved) node `id`: kind, field value, constant.
fn opnd_of(code: &[E], id: NodeId) -> (Kd, u32, f64) {
    match code.get(id as usize) {
        Some(&E::Num(v)) => (Kd::K, 0, v),
        Some(&E::Chan(c)) => (Kd::C, c, 0.0),
        Some(&E::ArgK(n)) => (Kd::A, n as u32, 0.0),
        Some(&E::Var(..)) => (Kd::V, id, 0.0),
        Some(&E::Local(..)) => (Kd::L, id, 0.0),
        _ => (Kd::N, id, 0.0),
    }
}

macro_rules! sel2 {
    ($h:ident, $a:expr, $b:expr) => {
        match ($a, $b) {
            (Kd::N, Kd::N) => $h::<ON, ON> as Handler,
            (Kd::N, Kd::K) => $h::<ON, OK> as Handler,
            (Kd::N, Kd::C) => $h::<ON, OC> as Handler,
            (Kd::N, Kd::A) => $h::<ON, OA> as Handler,
            (Kd::N, Kd::V) => $h::<ON, OV> as Handler,
            (Kd::N, Kd::L) => $h::<ON, OL> as Handler,
            (Kd::K, Kd::N) => $h::<OK, ON> as Handler,
            (Kd::K, Kd::K) => $h::<OK, OK> as Handler,
            (Kd::K, Kd::C) => $h::<OK, OC> as Handler,
            (Kd::K, Kd::A) => $h::<OK, OA> as Handler,
            (Kd::K, Kd::V) => $h::<OK, OV> as Handler,
            (Kd::K, Kd::L) => $h::<OK, OL> as Handler,
            (Kd::C, Kd::N) => $h::<OC, ON> as Handler,
            (Kd::C, Kd::K) => $h::<OC, OK> as Handler,
            (Kd::C, Kd::C) => $h::<OC, OC> as Handler,
            (Kd::C, Kd::A) => $h::<OC, OA> as Handler,
            (Kd::C, Kd::V) => $h::<OC, OV> as Handler,
            (Kd::C, Kd::L) => $h::<OC, OL> as Handler,
            (Kd::A, Kd::N) => $h::<OA, ON> as Handler,
            (Kd::A, Kd::K) => $h::<OA, OK> as Handler,
            (Kd::A, Kd::C) => $h::<OA, OC> as Handler,
            (Kd::A, Kd::A) => $h::<OA, OA> as Handler,
            (Kd::A, Kd::V) => $h::<OA, OV> as Handler,
            (Kd::A, Kd::L) => $h::<OA, OL> as Handler,
            (Kd::V, Kd::N) => $h::<OV, ON> as Handler,
            (Kd::V, Kd::K) => $h::<OV, OK> as Handler,
            (Kd::V, Kd::C) => $h::<OV, OC> as Handler,
            (Kd::V, Kd::A) => $h::<OV, OA> as Handler,
            (Kd::V, Kd::V) => $h::<OV, OV> as Handler,
            (Kd::V, Kd::L) => $h::<OV, OL> as Handler,
            (Kd::L, Kd::N) => $h::<OL, ON> as Handler,
            (Kd::L, Kd::K) => $h::<OL, OK> as Handler,
            (Kd::L, Kd::C) => $h::<OL, OC> as Handler,
            (Kd::L, Kd::A) => $h::<OL, OA> as Handler,
            (Kd::L, Kd::V) => $h::<OL, OV> as Handler,
            (Kd::L, Kd::L) => $h::<OL, OL> as Handler,
        }
    };
}
macro_rules! sel1 {
    ($h:ident, $F:ty, $a:expr) => {
        match $a {
            Kd::N => $h::<$F, ON> as Handler,
            Kd::K => $h::<$F, OK> as Handler,
            Kd::C => $h::<$F, OC> as Handler,
            Kd::A => $h::<$F, OA> as Handler,
            Kd::V => $h::<$F, OV> as Handler,
            Kd::L => $h::<$F, OL> as Handler,
        }
    };
}
macro_rules! sel0 {
    ($h:ident, $a:expr) => {
        match $a {
            Kd::N => $h::<ON> as Handler,
            Kd::K => $h::<OK> as Handler,
            Kd::C => $h::<OC> as Handler,
            Kd::A => $h::<OA> as Handler,
            Kd::V => $h::<OV> as Handler,
            Kd::L => $h::<OL> as Handler,
        }
    };
}

macro_rules! selc {
    ($h:ident, $F:expr, $a:expr) => {
        match $a {
            Kd::N => $h::<$F, ON> as Handler,
            Kd::K => $h::<$F, OK> as Handler,
            Kd::C => $h::<$F, OC> as Handler,
            Kd::A => $h::<$F, OA> as Handler,
            Kd::V => $h::<$F, OV> as Handler,
            Kd::L => $h::<$F, OL> as Handler,
        }
    };
}

/// `k` and `k2` with a term `k2 * x` / `x * k2` (forms in `affine_of`), in the tree's order.
fn h_affine<const F: u8, A: Opnd>(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    let x = A::get(cx, f, n.a, 0.0);
    match F {
        0 => n.k - n.k2 * x,
        1 => n.k2 * x + n.k,
        2 => x * n.k2 + n.k,
        3 => n.k + n.k2 * x,
        4 => n.k - x * n.k2,
        _ => n.k + x * n.k2,
    }
}

/// `k - k2*x`, `k2*x + k`, `x*k2 + k`, `k + k2*x`, `k - x*k2`, `k + x*k2`: (form, x, k, k2).
fn affine_of(code: &[E], e: &E) -> Option<(u8, NodeId, f64, f64)> {
    let c = |id: NodeId| code.get(id as usize).copied();
    match *e {
        E::KSub(k, b) => match c(b)? {
            E::KMul(k2, x) => Some((0, x, k, k2)),
            E::MulK(x, k2) => Some((4, x, k, k2)),
            _ => None,
        },
        E::AddK(a, k) => match c(a)? {
            E::KMul(k2, x) => Some((1, x, k, k2)),
            E::MulK(x, k2) => Some((2, x, k, k2)),
            _ => None,
        },
        E::KAdd(k, b) => match c(b)? {
            E::KMul(k2, x) => Some((3, x, k, k2)),
            E::MulK(x, k2) => Some((5, x, k, k2)),
            _ => None,
        },
        _ => None,
    }
}

fn h_add2<A: Opnd, B: Opnd>(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    let x = A::get(cx, f, n.a, n.k);
    x + B::get(cx, f, n.b, n.k2)
}
fn h_sub2<A: Opnd, B: Opnd>(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    let x = A::get(cx, f, n.a, n.k);
    x - B::get(cx, f, n.b, n.k2)
}
fn h_mul2<A: Opnd, B: Opnd>(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    let x = A::get(cx, f, n.a, n.k);
    x * B::get(cx, f, n.b, n.k2)
}
fn h_div2<A: Opnd, B: Opnd>(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    // Radiance 6.0a (as built, fast-math): a zero or NaN denominator is a
    // division by zero, and the denominator itself (0, -0 or NaN) is returned.
    let den = B::get(cx, f, n.b, n.k2);
    if den == 0.0 || den.is_nan() {
        cx.errno = ERANGE;
        return den;
    }
    A::get(cx, f, n.a, n.k) / den
}

trait Fun {
    fn f(x: f64) -> f64;
}
macro_rules! fun {
    ($t:ident, $f:path) => {
        struct $t;
        impl Fun for $t {
            #[inline(always)]
            fn f(x: f64) -> f64 {
                $f(x)
            }
        }
    };
}
fun!(FSqrt, f64::sqrt);
fun!(FExp, f64::exp);
fun!(FSin, f64::sin);
fun!(FCos, f64::cos);
fun!(FAcos, f64::acos);
fn h_lib1<F: Fun, A: Opnd>(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    cx.errno = 0;
    let x = A::get(cx, f, n.a, n.k);
    cx.lib_end(F::f(x))
}
fn h_powk1<A: Opnd>(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    cx.errno = 0;
    let x = A::get(cx, f, n.a, n.k);
    cx.lib_end(x.powf(n.k2))
}

/// `bound(k1, x, k2) = if(k1 - x, k1, if(x - k2, k2, x))` at `id`, `x` a node whose
/// repeated evaluation has no effect and gives the same value: (x, k1, k2).
fn bound_of(code: &[E], id: NodeId) -> Option<(NodeId, f64, f64)> {
    let c = |id: NodeId| code.get(id as usize).copied();
    let E::If(c1, a1, b1) = c(id)? else { return None };
    let E::KSub(k1, x) = c(c1)? else { return None };
    let E::If(c2, a2, b2) = c(b1)? else { return None };
    let E::SubK(x2, k2) = c(c2)? else { return None };
    let same = |n: NodeId, v: f64| matches!(c(n), Some(E::Num(u)) if u.to_bits() == v.to_bits());
    let stable = matches!(c(x)?, E::Var(..) | E::Local(..) | E::Param(_) | E::Chan(_) | E::Num(_) | E::Input(_));
    (x2 == x && b2 == x && stable && same(a1, k1) && same(a2, k2)).then_some((x, k1, k2))
}

fn inst(id: NodeId, e: &E, code: &[E], opt: bool) -> Inst {
    let mk = |h: Handler, a: u32, b: u32, c: u32, k: f64| Inst { h, k, k2: 0.0, a, b, c, l: LibFn::If };
    if opt {
        match *e {
            // a cached `arg(k)`
            E::Var(k, b) => {
                if let Some(&E::ArgK(n)) = code.get(b as usize) {
                    return mk(h_var_argk, k, n as u32, 0, 0.0);
                }
            }
            // `if` on a difference with a constant: the condition without a call
            // acos(bound(k1, x, k2)) (rayinit.cal's Acos)
            E::Un(LibFn::Acos, a) if bound_of(code, a).is_some() => {
                let (x, k1, k2) = bound_of(code, a).unwrap_or((0, 0.0, 0.0));
                let (kx, xx, _) = opnd_of(code, x);
                let h = if kx == Kd::K { h_acos_bound::<ON> } else { sel0!(h_acos_bound, kx) };
                let xx = if kx == Kd::K { x } else { xx };
                return Inst { k2, ..mk(h, xx, 0, 0, k1) };
            }
            E::If(..) if bound_of(code, id).is_some() => {
                let (x, k1, k2) = bound_of(code, id).unwrap_or((0, 0.0, 0.0));
                let (kx, xx, _) = opnd_of(code, x);
                let h = if kx == Kd::K { h_bound::<ON> } else { sel0!(h_bound, kx) };
                let xx = if kx == Kd::K { x } else { xx };
                return Inst { k2, ..mk(h, xx, 0, 0, k1) };
            }
            E::If(c, a, b) => match code.get(c as usize) {
                Some(&E::KSub(k, x)) if opnd_of(code, x).0 != Kd::K => {
                    return mk(sel0!(h_if_ksub, opnd_of(code, x).0), opnd_of(code, x).1, a, b, k)
                }
                Some(&E::SubK(x, k)) if opnd_of(code, x).0 != Kd::K => {
                    return mk(sel0!(h_if_subk, opnd_of(code, x).0), opnd_of(code, x).1, a, b, k)
                }
                Some(&E::AddK(x, k)) if opnd_of(code, x).0 != Kd::K => {
                    return mk(sel0!(h_if_addk, opnd_of(code, x).0), opnd_of(code, x).1, a, b, k)
                }
                _ => {}
            },
            E::PowK(a, k) => {
                if let Some(&E::AddK(x, k2)) = code.get(a as usize) {
                    if let Some(&E::Chan(c)) = code.get(x as usize) {
                        return Inst { k2, ..mk(h_pow_chan_addk, c, 0, 0, k) };
                    }
                }
                let (ka, xa, ka_k) = opnd_of(code, a);
                let h = sel0!(h_powk1, ka);
                return Inst { k2: k, ..mk(h, xa, 0, 0, ka_k) };
            }
            E::AddK(..) | E::KAdd(..) | E::KSub(..) if affine_of(code, e).is_some_and(|a| opnd_of(code, a.1).0 != Kd::K) => {
                let (form, x, k, k2) = affine_of(code, e).unwrap_or((0, 0, 0.0, 0.0));
                let (kx, xx, _) = opnd_of(code, x);
                let h = match form {
                    0 => selc!(h_affine, 0, kx),
                    1 => selc!(h_affine, 1, kx),
                    2 => selc!(h_affine, 2, kx),
                    3 => selc!(h_affine, 3, kx),
                    4 => selc!(h_affine, 4, kx),
                    _ => selc!(h_affine, 5, kx),
                };
                return Inst { k2, ..mk(h, xx, 0, 0, k) };
            }
            E::Add(..)
            | E::AddK(..)
            | E::KAdd(..)
            | E::Sub(..)
            | E::SubK(..)
            | E::KSub(..)
            | E::Mul(..)
            | E::MulK(..)
            | E::KMul(..)
            | E::CMul(..)
            | E::Div(..)
            | E::DivK(..) => {
                let o = |id: NodeId| opnd_of(code, id);
                let kn = |k: f64| (Kd::K, 0, k);
                let (op, x, y) = match *e {
                    E::Add(a, b) => (0, o(a), o(b)),
                    E::AddK(a, k) => (0, o(a), kn(k)),
                    E::KAdd(k, b) => (0, kn(k), o(b)),
                    E::Sub(a, b) => (1, o(a), o(b)),
                    E::SubK(a, k) => (1, o(a), kn(k)),
                    E::KSub(k, b) => (1, kn(k), o(b)),
                    E::Mul(a, b) => (2, o(a), o(b)),
                    E::MulK(a, k) => (2, o(a), kn(k)),
                    E::KMul(k, b) => (2, kn(k), o(b)),
                    E::CMul(c, b) => (2, (Kd::C, c, 0.0), o(b)),
                    E::Div(a, b) => (3, o(a), o(b)),
                    _ => match *e {
                        E::DivK(a, k) => (3, o(a), kn(k)),
                        _ => return mk(h_rare, id, 0, 0, 0.0),
                    },
                };
                let h = match op {
                    0 => sel2!(h_add2, x.0, y.0),
                    1 => sel2!(h_sub2, x.0, y.0),
                    2 => sel2!(h_mul2, x.0, y.0),
                    _ => sel2!(h_div2, x.0, y.0),
                };
                return Inst { k2: y.2, ..mk(h, x.1, y.1, 0, x.2) };
            }
            E::Un(l @ (LibFn::Sqrt | LibFn::Exp | LibFn::Sin | LibFn::Cos | LibFn::Acos), a) => {
                let (ka, xa, k) = opnd_of(code, a);
                let h = match l {
                    LibFn::Sqrt => sel1!(h_lib1, FSqrt, ka),
                    LibFn::Exp => sel1!(h_lib1, FExp, ka),
                    LibFn::Sin => sel1!(h_lib1, FSin, ka),
                    LibFn::Cos => sel1!(h_lib1, FCos, ka),
                    _ => sel1!(h_lib1, FAcos, ka),
                };
                return mk(h, xa, 0, 0, k);
            }
            _ => {}
        }
    }
    match *e {
        E::Num(v) => mk(h_num, 0, 0, 0, v),
        E::RNum(v) => mk(h_rnum, 0, 0, 0, v),
        E::Chan(c) => mk(h_chan, c, 0, 0, 0.0),
        E::Var(k, b) => mk(h_var, k, b, 0, 0.0),
        E::Local(k, b) => mk(h_local, k, b, 0, 0.0),
        E::ArgK(n) => mk(h_argk, n as u32, 0, 0, 0.0),
        E::Neg(a) => mk(h_neg, a, 0, 0, 0.0),
        E::Add(a, b) => mk(h_add, a, b, 0, 0.0),
        E::AddK(a, k) => mk(h_addk, a, 0, 0, k),
        E::KAdd(k, b) => mk(h_kadd, b, 0, 0, k),
        E::Sub(a, b) => mk(h_sub, a, b, 0, 0.0),
        E::SubK(a, k) => mk(h_subk, a, 0, 0, k),
        E::KSub(k, b) => mk(h_ksub, b, 0, 0, k),
        E::Mul(a, b) => mk(h_mul, a, b, 0, 0.0),
        E::MulK(a, k) => mk(h_mulk, a, 0, 0, k),
        E::KMul(k, b) => mk(h_kmul, b, 0, 0, k),
        E::CMul(c, b) => mk(h_cmul, c, b, 0, 0.0),
        E::Div(a, b) => mk(h_div, a, b, 0, 0.0),
        E::DivK(a, k) => mk(h_divk, a, 0, 0, k),
        E::PowK(a, k) => mk(h_powk, a, 0, 0, k),
        E::Un(l, a) => {
            let h: Handler = match l {
                LibFn::Sqrt => h_sqrt,
                LibFn::Exp => h_exp,
                LibFn::Sin => h_sin,
                LibFn::Cos => h_cos,
                LibFn::Acos => h_acos,
                _ => h_un,
            };
            Inst { h, k: 0.0, k2: 0.0, a, b: 0, c: 0, l }
        }
        E::If(a, b, c) => mk(h_if, a, b, c, 0.0),
        E::Select(s, k) => mk(h_select, s, k, 0, 0.0),
        _ => mk(h_rare, id, 0, 0, 0.0),
    }
}

fn h_num(_: &mut Ctx<'_>, _: &FrameRef<'_>, n: &Inst) -> f64 {
    n.k
}
fn h_rnum(cx: &mut Ctx<'_>, _: &FrameRef<'_>, n: &Inst) -> f64 {
    cx.errno = 0;
    n.k
}
fn h_chan(cx: &mut Ctx<'_>, _: &FrameRef<'_>, n: &Inst) -> f64 {
    cx.env.channel(n.a as usize)
}
fn h_var(cx: &mut Ctx<'_>, _: &FrameRef<'_>, n: &Inst) -> f64 {
    let k = n.a as usize;
    let ep = cx.epoch;
    let s = cx.st.slots[k];
    if s.0 == ep {
        return s.1;
    }
    cx.st.slots[k].0 = ep;
    let v = cx.ev(&GLOBAL, n.b);
    cx.st.slots[k].1 = v;
    v
}
fn h_local(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    let k = f.base + n.a as usize;
    let ep = cx.epoch;
    let s = cx.st.slots[k];
    if s.0 == ep {
        return s.1;
    }
    let v = cx.ev(f, n.b);
    cx.st.slots[k] = (ep, v);
    v
}
fn h_argk(cx: &mut Ctx<'_>, _: &FrameRef<'_>, n: &Inst) -> f64 {
    cx.errno = 0;
    let v = cx.arg_value(n.a as i32 as i64);
    cx.lib_end(v)
}
fn h_neg(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    -cx.ev(f, n.a)
}
fn h_add(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    cx.ev(f, n.a) + cx.ev(f, n.b)
}
fn h_addk(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    cx.ev(f, n.a) + n.k
}
fn h_kadd(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    n.k + cx.ev(f, n.a)
}
fn h_sub(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    cx.ev(f, n.a) - cx.ev(f, n.b)
}
fn h_subk(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    cx.ev(f, n.a) - n.k
}
fn h_ksub(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    n.k - cx.ev(f, n.a)
}
fn h_mul(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    cx.ev(f, n.a) * cx.ev(f, n.b)
}
fn h_mulk(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    cx.ev(f, n.a) * n.k
}
fn h_kmul(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    n.k * cx.ev(f, n.a)
}
fn h_cmul(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    cx.env.channel(n.a as usize) * cx.ev(f, n.b)
}
fn h_div(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    // Radiance 6.0a (as built, fast-math): a zero or NaN denominator is a
    // division by zero, and the denominator itself (0, -0 or NaN) is returned.
    let den = cx.ev(f, n.b);
    if den == 0.0 || den.is_nan() {
        cx.errno = ERANGE;
        return den;
    }
    cx.ev(f, n.a) / den
}
fn h_divk(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    cx.ev(f, n.a) / n.k
}
fn h_powk(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    cx.errno = 0;
    let x = cx.ev(f, n.a);
    cx.lib_end(x.powf(n.k))
}
macro_rules! unary_handler {
    ($name:ident, $f:expr) => {
        fn $name(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
            cx.errno = 0;
            let x = cx.ev(f, n.a);
            cx.lib_end($f(x))
        }
    };
}
unary_handler!(h_sqrt, f64::sqrt);
unary_handler!(h_exp, f64::exp);
unary_handler!(h_sin, f64::sin);
unary_handler!(h_cos, f64::cos);
unary_handler!(h_acos, f64::acos);
fn h_un(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    cx.errno = 0;
    let x = cx.ev(f, n.a);
    let r = match n.l.unary() {
        Some(u) => u(x),
        None => 0.0,
    };
    cx.lib_end(r)
}
fn h_if(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    cx.errno = 0;
    let v = if cx.ev(f, n.a) > 0.0 { cx.ev(f, n.b) } else { cx.ev(f, n.c) };
    cx.lib_end(v)
}
fn h_var_argk(cx: &mut Ctx<'_>, _: &FrameRef<'_>, n: &Inst) -> f64 {
    let k = n.a as usize;
    let ep = cx.epoch;
    let s = cx.st.slots[k];
    if s.0 == ep {
        return s.1;
    }
    cx.st.slots[k].0 = ep;
    cx.errno = 0;
    let v = cx.arg_value(n.b as i32 as i64);
    let v = cx.lib_end(v);
    cx.st.slots[k].1 = v;
    v
}
/// `if(k - x, a, b)`
fn h_if_ksub<A: Opnd>(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    cx.errno = 0;
    let c = n.k - A::get(cx, f, n.a, 0.0);
    let v = if c > 0.0 { cx.ev(f, n.b) } else { cx.ev(f, n.c) };
    cx.lib_end(v)
}
/// `if(x - k, a, b)`
fn h_if_subk<A: Opnd>(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    cx.errno = 0;
    let c = A::get(cx, f, n.a, 0.0) - n.k;
    let v = if c > 0.0 { cx.ev(f, n.b) } else { cx.ev(f, n.c) };
    cx.lib_end(v)
}
/// `if(x + k, a, b)`
fn h_if_addk<A: Opnd>(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    cx.errno = 0;
    let c = A::get(cx, f, n.a, 0.0) + n.k;
    let v = if c > 0.0 { cx.ev(f, n.b) } else { cx.ev(f, n.c) };
    cx.lib_end(v)
}
/// `bound(k, x, k2)` of a stable `x` (see `inst`): both `if`s, `x` evaluated once.
fn h_acos_bound<A: Opnd>(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    cx.errno = 0;
    let b = h_bound::<A>(cx, f, n);
    cx.lib_end(b.acos())
}
#[inline(always)]
fn h_bound<A: Opnd>(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    cx.errno = 0;
    let x = A::get(cx, f, n.a, 0.0);
    let v = if n.k - x > 0.0 {
        n.k
    } else {
        cx.errno = 0;
        let r = if x - n.k2 > 0.0 { n.k2 } else { x };
        cx.lib_end(r)
    };
    cx.lib_end(v)
}
/// `($c + k2) ^ k`
fn h_pow_chan_addk(cx: &mut Ctx<'_>, _: &FrameRef<'_>, n: &Inst) -> f64 {
    cx.errno = 0;
    let x = cx.env.channel(n.a as usize) + n.k2;
    cx.lib_end(x.powf(n.k))
}
fn h_select(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    cx.select(f, n.a, n.b)
}
fn h_rare(cx: &mut Ctx<'_>, f: &FrameRef<'_>, n: &Inst) -> f64 {
    cx.ev_rare(f, n.a)
}

// ---------------------------------------------------------------- evaluation

/// Reusable evaluation storage (variable caches and call frames): per slot the
/// epoch it was computed in and its value.
#[derive(Default, Debug)]
pub(crate) struct EvalState {
    slots: Vec<(u32, f64)>,
    epoch: u32,
    /// Register file of the linear code (see [`vm`]) and the id of the code
    /// whose constants it holds (0: none).
    regs: Vec<f64>,
    regs_id: u64,
}

impl EvalState {
    pub(crate) const fn new() -> Self {
        EvalState { slots: Vec::new(), epoch: 0, regs: Vec::new(), regs_id: 0 }
    }

    /// Start a new evaluation (all cached variables become stale).
    #[inline]
    pub(crate) fn begin(&mut self, prog: &Program) {
        self.epoch = self.epoch.wrapping_add(1);
        if self.epoch == 0 {
            self.slots.iter_mut().for_each(|m| m.0 = 0);
            self.epoch = 1;
        }
        let n = prog.nglobal as usize;
        if self.slots.len() != n {
            self.slots.truncate(n);
            self.slots.resize(n, (0, 0.0));
        }
    }
}

#[derive(Clone, Copy)]
pub(crate) struct FrameRef<'f> {
    parent: Option<&'f FrameRef<'f>>,
    args: &'f [NodeId],
    base: usize,
}

const GLOBAL: FrameRef<'static> = FrameRef { parent: None, args: &[], base: 0 };

pub(crate) struct Ctx<'a> {
    prog: &'a Program,
    code: &'a [E],
    insts: &'a [Inst],
    env: &'a dyn Env,
    inputs: &'a [f64],
    st: &'a mut EvalState,
    pub errno: u8,
    checked: bool,
    /// `env.nargs()`, asked once per evaluation (`usize::MAX`: not yet).
    nargs: usize,
    /// `st.epoch` (fixed during an evaluation).
    epoch: u32,
    fatal: u32,
    fatal_msg: Option<String>,
    depth: u32,
    calls: u64,
}

impl<'a> Ctx<'a> {
    #[inline]
    pub(crate) fn new(prog: &'a Program, env: &'a dyn Env, inputs: &'a [f64], st: &'a mut EvalState) -> Self {
        let epoch = st.epoch;
        Ctx {
            prog,
            code: &prog.code,
            insts: &prog.insts,
            env,
            inputs,
            st,
            errno: 0,
            checked: prog.checked,
            nargs: usize::MAX,
            epoch,
            fatal: 0,
            fatal_msg: None,
            depth: 0,
            calls: 0,
        }
    }

    #[inline]
    pub(crate) fn root(&mut self, r: NodeId) -> f64 {
        let d = self.prog.depth.get(r as usize).copied().unwrap_or(0);
        self.depth = d;
        if d < 2000 {
            if let Some(e) = self.prog.vm.entry(r) {
                return self.run_vm(e);
            }
            return self.ev(&GLOBAL, r);
        }
        // static depth bounds the stack needed by this root (variables included)
        let need = (d as usize) * FRAME_BYTES + RED_ZONE;
        stacker::maybe_grow(need, need.max(STACK_SEGMENT), || self.ev(&GLOBAL, r))
    }

    /// The fatal error of the evaluation so far, if any.
    #[inline]
    pub(crate) fn fatal(&self) -> Option<String> {
        if self.fatal == 0 && self.fatal_msg.is_none() {
            return None;
        }
        self.fatal_slow()
    }

    #[cold]
    fn fatal_slow(&self) -> Option<String> {
        if self.fatal != 0 {
            Some(self.prog.msgs.get(self.fatal as usize - 1).cloned().unwrap_or_default())
        } else {
            self.fatal_msg.clone()
        }
    }

    #[cold]
    fn set_fatal(&mut self, m: &str) {
        if self.fatal == 0 && self.fatal_msg.is_none() {
            self.fatal_msg = Some(m.to_string());
        }
    }

    #[inline(always)]
    fn lib_end(&mut self, v: f64) -> f64 {
        if self.errno == 0 && self.checked && !v.is_finite() {
            self.errno = if v.is_nan() { EDOM } else { ERANGE };
        }
        if self.errno != 0 {
            0.0
        } else {
            v
        }
    }

    #[inline(always)]
    fn ev(&mut self, f: &FrameRef, id: NodeId) -> f64 {
        let insts = self.insts;
        let n = &insts[id as usize];
        (n.h)(self, f, n)
    }

    /// `arg(n)` (after the errno reset).
    #[inline(always)]
    fn arg_value(&mut self, n: i64) -> f64 {
        if self.nargs == usize::MAX {
            self.nargs = self.env.nargs();
        }
        let na = self.nargs;
        if n < 1 {
            na as f64
        } else if n as usize > na {
            self.set_fatal(&format!("missing real argument {n}"));
            0.0
        } else {
            self.env.arg(n as usize)
        }
    }

    /// `select(pool[s], pool[s+1..s+n])`
    fn select(&mut self, f: &FrameRef, s: u32, n: u32) -> f64 {
        let prog = self.prog;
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

    #[inline(never)]
    fn ev_rare(&mut self, f: &FrameRef, id: NodeId) -> f64 {
        let prog = self.prog;
        match self.code[id as usize] {
            E::Param(i) => {
                let k = f.base + i as usize;
                let ep = self.epoch;
                let s = self.st.slots[k];
                if s.0 == ep {
                    return s.1;
                }
                let a = f.args[i as usize];
                let v = match f.parent {
                    Some(p) => self.ev(p, a),
                    None => self.ev(&GLOBAL, a),
                };
                self.st.slots[k] = (ep, v);
                v
            }
            E::Input(i) => self.inputs.get(i as usize).copied().unwrap_or(0.0),
            E::Pow(a, b) => {
                // C evaluates pow()'s arguments right to left here
                self.errno = 0;
                let y = self.ev(f, b);
                let x = self.ev(f, a);
                let d = x.powf(y);
                self.lib_end(d)
            }
            E::Atan2(a, b) => {
                self.errno = 0;
                let x = self.ev(f, b);
                let y = self.ev(f, a);
                self.lib_end(y.atan2(x))
            }
            E::Wrap(a) => {
                self.errno = 0;
                let v = self.ev(f, a);
                self.lib_end(v)
            }
            E::Select(s, n) => self.select(f, s, n),
            E::Min(s, n) | E::Max(s, n) => {
                self.errno = 0;
                let is_max = matches!(self.code[id as usize], E::Max(..));
                let args = &prog.pool[s as usize..(s + n) as usize];
                let mut m = self.ev(f, args[0]);
                for &a in args[1..].iter().rev() {
                    let v = self.ev(f, a);
                    m = lib_fns::minmax_step(is_max, m, v);
                }
                self.lib_end(m)
            }
            E::Noise(lib, s) => {
                self.errno = 0;
                let args = &prog.pool[s as usize..s as usize + 3];
                let x = self.ev(f, args[0]);
                let y = self.ev(f, args[1]);
                let z = self.ev(f, args[2]);
                let v = lib_fns::noise_value(lib, x, y, z);
                self.lib_end(v)
            }
            E::Arg(a) => {
                self.errno = 0;
                let n = lib_fns::c_int(self.ev(f, a) + 0.5) as i64;
                let v = self.arg_value(n);
                self.lib_end(v)
            }
            E::In(a) => {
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
            E::SourceCorr(a, b) => {
                self.errno = 0;
                let v = self.source_corr(f, a, b);
                self.lib_end(v)
            }
            E::SourceAngle(phi, a) => {
                self.errno = 0;
                let v = self.source_angle(f, phi, a);
                self.lib_end(v)
            }
            E::Call(fid, start) => {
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
                let base = self.st.slots.len();
                let ns = fun.nslots as usize;
                self.st.slots.resize(base + ns, (0, 0.0));
                let args = &prog.pool[start as usize..(start + fun.nparams) as usize];
                let child = FrameRef { parent: Some(f), args, base };
                let need = charge as usize * FRAME_BYTES + RED_ZONE;
                let v = stacker::maybe_grow(need, need.max(STACK_SEGMENT), || self.ev(&child, fun.body));
                self.st.slots.truncate(base);
                self.depth -= charge;
                v
            }
            E::Fatal(m) => {
                if self.fatal == 0 && self.fatal_msg.is_none() {
                    self.fatal = m + 1;
                }
                0.0
            }
            // handled by their own handlers (see `inst`)
            _ => 0.0,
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
