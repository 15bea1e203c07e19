//! Lexer, parser and name table for the `.cal` language, following the
//! behaviour of Radiance's `calexpr.c` / `caldefn.c` (scanning, grammar,
//! parse-time constant reduction, context-qualified names).

use crate::lib_fns::{self, LibFn, LibSet, MathMode};
use crate::CalError;
use std::collections::HashMap;
use std::sync::Arc;

/// Context mark character.
pub(crate) const CNTXMARK: u8 = b'`';
/// Longest identifier kept (longer names are truncated like Radiance does).
const RMAXWORD: usize = 127;
/// Longest context path.
const MAXCNTX: usize = 1023;
/// Maximum nesting depth of a parsed expression tree.
pub(crate) const MAX_AST_DEPTH: u32 = 400;

/// Binary operators.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Op {
    Add,
    Sub,
    Mul,
    Div,
    Pow,
}

/// Head of a call: a named slot or a function-valued parameter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Head {
    Slot(u32),
    Param(u16),
}

/// Parsed expression.
#[derive(Clone, Debug)]
pub(crate) enum Ast {
    Num(f64),
    Chan(u32),
    Var(u32),
    Param(u16),
    Call(Head, Vec<Ast>),
    Neg(Box<Ast>),
    Bin(Op, Box<Ast>, Box<Ast>),
}

impl Ast {
    pub(crate) fn depth(&self) -> u32 {
        match self {
            Ast::Num(_) | Ast::Chan(_) | Ast::Var(_) | Ast::Param(_) => 1,
            Ast::Neg(a) => a.depth() + 1,
            Ast::Bin(_, a, b) => a.depth().max(b.depth()) + 1,
            Ast::Call(_, args) => args.iter().map(|a| a.depth()).max().unwrap_or(0) + 1,
        }
    }
}

/// A definition (`name = e`, `name : e`, `f(a,b) = e`, ...).
#[derive(Debug)]
pub(crate) struct Def {
    /// `:` (constant) rather than `=`.
    pub colon: bool,
    /// Parameter names for a function definition.
    pub params: Option<Vec<String>>,
    pub body: Ast,
    /// Parameter used as a value.
    pub val_used: Vec<bool>,
    /// Parameter used as a function head.
    pub fn_used: Vec<bool>,
    /// "file, line N" for messages.
    #[allow(dead_code)]
    pub origin: String,
}

/// A named variable/function (Radiance's VARDEF).
#[derive(Debug, Clone)]
pub(crate) struct Slot {
    pub name: String,
    pub lib: Option<LibFn>,
    pub def: Option<Arc<Def>>,
}

/// An output channel assignment `$N = expr` (rcalc).
#[derive(Debug, Clone)]
pub(crate) struct OutChan {
    pub chan: u32,
    pub expr: Arc<Ast>,
}

/// The name table with the current context.
#[derive(Debug, Clone)]
pub(crate) struct Names {
    pub slots: Vec<Slot>,
    pub map: HashMap<String, u32>,
    pub context: String,
    pub libset: LibSet,
    pub mode: MathMode,
    /// Parse-time constant reduction (Radiance's E_RCONST).
    pub rconst: bool,
    /// Accept `$N = expr` statements (Radiance's E_OUTCHAN).
    pub outchan: bool,
    pub outchans: Vec<OutChan>,
}

impl Names {
    pub(crate) fn new(libset: LibSet, mode: MathMode) -> Self {
        Names {
            slots: Vec::new(),
            map: HashMap::new(),
            context: String::new(),
            libset,
            mode,
            rconst: true,
            outchan: false,
            outchans: Vec::new(),
        }
    }

    /// Set the context path like `calcontext()`.
    pub(crate) fn set_context(&mut self, ctx: &str) {
        let b = ctx.as_bytes();
        let mut i = 0;
        while i < b.len() && b[i] == CNTXMARK {
            i += 1;
        }
        if i == b.len() {
            self.context.clear();
            return;
        }
        let mut c = String::from("`");
        for &ch in &b[i..] {
            if c.len() >= MAXCNTX {
                break;
            }
            if is_id(ch as i32) {
                c.push(ch as char);
            } else {
                c.push('_');
            }
        }
        while c.ends_with('`') {
            c.pop();
        }
        self.context = c;
    }

    /// `qualname()`: the name qualified at context level `lvl`.
    pub(crate) fn qualname(&self, nam: &str, lvl: usize) -> Option<String> {
        let mut nam = nam;
        if let Some(rest) = nam.strip_prefix('`') {
            if lvl > 0 {
                return None;
            }
            nam = rest;
        }
        if let Some(stripped) = nam.strip_suffix('`') {
            if lvl > 0 {
                return None;
            }
            return Some(stripped.to_string());
        }
        let ctx = self.context.as_bytes();
        let mut p = 0usize;
        for _ in 0..lvl {
            if p >= ctx.len() {
                return None;
            }
            p += 1;
            while p < ctx.len() && ctx[p] != CNTXMARK {
                p += 1;
            }
        }
        let mut s = String::with_capacity(nam.len() + ctx.len() - p);
        s.push_str(nam);
        s.push_str(&self.context[p..]);
        Some(s)
    }

    /// `varlookup()`: most qualified existing match.
    pub(crate) fn lookup(&self, name: &str) -> Option<u32> {
        let mut lvl = 0;
        while let Some(q) = self.qualname(name, lvl) {
            if let Some(&id) = self.map.get(&q) {
                return Some(id);
            }
            lvl += 1;
        }
        None
    }

    fn create(&mut self, key: String, lib: Option<LibFn>) -> u32 {
        let id = self.slots.len() as u32;
        self.map.insert(key.clone(), id);
        self.slots.push(Slot { name: key, lib, def: None });
        id
    }

    /// `varinsert()`: link to a name referenced in an expression.
    pub(crate) fn insert_ref(&mut self, name: &str) -> u32 {
        if let Some(id) = self.lookup(name) {
            return id;
        }
        let lib = lib_fns::lookup(self.libset, name);
        let key = if lib.is_some() {
            name.to_string()
        } else {
            self.qualname(name, 0).unwrap_or_else(|| name.to_string())
        };
        self.create(key, lib)
    }

    /// Exact (already qualified) slot, created if missing.
    pub(crate) fn insert_exact(&mut self, qname: &str) -> u32 {
        if let Some(&id) = self.map.get(qname) {
            return id;
        }
        let lib = lib_fns::lookup(self.libset, qname);
        self.create(qname.to_string(), lib)
    }

    /// Install a definition for the name given in the source.
    pub(crate) fn set_def(&mut self, name: &str, def: Def) {
        let q = self.qualname(name, 0).unwrap_or_else(|| name.to_string());
        let id = self.insert_exact(&q);
        self.slots[id as usize].def = Some(Arc::new(def));
    }

    /// Parse and install all statements of `src`.
    pub(crate) fn compile_source(&mut self, src: &str, origin: &str) -> Result<(), CalError> {
        let mut p = Parser::new(self, src.as_bytes(), origin);
        p.escan()?;
        while p.nextc != EOF {
            p.statement()?;
        }
        Ok(())
    }

    /// Parse a single expression (whole string).
    pub(crate) fn parse_expr(&mut self, src: &str, origin: &str) -> Result<Ast, CalError> {
        let mut p = Parser::new(self, src.as_bytes(), origin);
        p.escan()?;
        let e = p.e1()?;
        if p.nextc != EOF {
            return Err(p.syntax("unexpected character"));
        }
        Ok(e)
    }
}

pub(crate) const EOF: i32 = -1;

pub(crate) fn is_id(c: i32) -> bool {
    (0..128).contains(&c)
        && ((c as u8).is_ascii_alphanumeric() || c == b'_' as i32 || c == b'.' as i32 || c == CNTXMARK as i32)
}
fn is_alpha(c: i32) -> bool {
    (0..128).contains(&c) && (c as u8).is_ascii_alphabetic()
}
fn is_digit(c: i32) -> bool {
    (b'0' as i32..=b'9' as i32).contains(&c)
}
fn is_space(c: i32) -> bool {
    matches!(c, 9..=13 | 32)
}

struct Parser<'a> {
    names: &'a mut Names,
    src: &'a [u8],
    pos: usize,
    line: usize,
    line_start: usize,
    origin: &'a str,
    nextc: i32,
    params: Option<Vec<String>>,
    depth: u32,
}

impl<'a> Parser<'a> {
    fn new(names: &'a mut Names, src: &'a [u8], origin: &'a str) -> Self {
        Parser { names, src, pos: 0, line: 1, line_start: 0, origin, nextc: EOF, params: None, depth: 0 }
    }

    fn syntax(&self, msg: &str) -> CalError {
        let line_end = self.src[self.line_start.min(self.src.len())..]
            .iter()
            .position(|&c| c == b'\n')
            .map(|p| p + self.line_start)
            .unwrap_or(self.src.len());
        let text = String::from_utf8_lossy(&self.src[self.line_start.min(line_end)..line_end]);
        let col = self.pos.saturating_sub(self.line_start).saturating_sub(1);
        let loc = if self.origin.is_empty() {
            format!("line {}", self.line)
        } else {
            format!("{}, line {}", self.origin, self.line)
        };
        CalError(format!("{loc}: {msg}\n{text}\n{}^", " ".repeat(col.min(200))))
    }

    fn raw(&mut self) -> i32 {
        if self.pos >= self.src.len() {
            return EOF;
        }
        let c = self.src[self.pos];
        self.pos += 1;
        if c == 0 {
            self.pos = self.src.len();
            return EOF;
        }
        if c == b'\n' {
            self.line += 1;
            self.line_start = self.pos;
        }
        c as i32
    }

    /// Radiance's `escan()`: returns the character literally next, leaves
    /// the next non-blank (comment-skipped) character in `nextc`.
    fn escan(&mut self) -> Result<i32, CalError> {
        let mut lnext: Option<i32> = None;
        loop {
            self.nextc = self.raw();
            if lnext.is_none() {
                lnext = Some(self.nextc);
            }
            if self.nextc == b'{' as i32 {
                let mut depth = 1u32;
                while depth > 0 {
                    let c = self.raw();
                    if c == EOF {
                        return Err(self.syntax("'}' expected"));
                    } else if c == b'{' as i32 {
                        depth += 1;
                    } else if c == b'}' as i32 {
                        depth -= 1;
                    }
                }
                // continue scanning after the comment
                self.nextc = b' ' as i32;
            }
            if !is_space(self.nextc) {
                break;
            }
        }
        Ok(lnext.unwrap_or(EOF))
    }

    fn getname(&mut self) -> Result<String, CalError> {
        let mut s = String::new();
        let mut lnext = self.nextc;
        while is_id(lnext) {
            if s.len() < RMAXWORD {
                s.push(lnext as u8 as char);
            }
            lnext = self.escan()?;
        }
        Ok(s)
    }

    fn getinum(&mut self) -> Result<u32, CalError> {
        let mut n: u32 = 0;
        let mut lnext = self.nextc;
        while is_digit(lnext) {
            n = n.saturating_mul(10).saturating_add((lnext - b'0' as i32) as u32);
            lnext = self.escan()?;
        }
        Ok(n)
    }

    fn getnum(&mut self) -> Result<f64, CalError> {
        let mut s = String::new();
        let mut lnext = self.nextc;
        while is_digit(lnext) && s.len() < RMAXWORD {
            s.push(lnext as u8 as char);
            lnext = self.escan()?;
        }
        if lnext == b'.' as i32 && s.len() < RMAXWORD {
            s.push('.');
            lnext = self.escan()?;
            if s.len() == 1 && !is_digit(lnext) {
                return Err(self.syntax("badly formed number"));
            }
            while is_digit(lnext) && s.len() < RMAXWORD {
                s.push(lnext as u8 as char);
                lnext = self.escan()?;
            }
        }
        if (lnext == b'e' as i32 || lnext == b'E' as i32) && s.len() < RMAXWORD {
            s.push('e');
            lnext = self.escan()?;
            if (lnext == b'-' as i32 || lnext == b'+' as i32) && s.len() < RMAXWORD {
                s.push(lnext as u8 as char);
                lnext = self.escan()?;
            }
            if !is_digit(lnext) {
                return Err(self.syntax("missing exponent"));
            }
            while is_digit(lnext) && s.len() < RMAXWORD {
                s.push(lnext as u8 as char);
                lnext = self.escan()?;
            }
        }
        Ok(crate::rcalc::atof(&s))
    }

    fn enter(&mut self) -> Result<(), CalError> {
        self.depth += 1;
        if self.depth > MAX_AST_DEPTH {
            return Err(self.syntax("expression too deeply nested"));
        }
        Ok(())
    }

    fn check_depth(&self, d: u32) -> Result<(), CalError> {
        if d > MAX_AST_DEPTH {
            return Err(self.syntax("expression too complex"));
        }
        Ok(())
    }

    fn e1(&mut self) -> Result<Ast, CalError> {
        self.enter()?;
        let mut a = self.e2()?;
        let mut da = a.depth();
        while self.nextc == b'+' as i32 || self.nextc == b'-' as i32 {
            let op = if self.nextc == b'+' as i32 { Op::Add } else { Op::Sub };
            self.escan()?;
            let b = self.e2()?;
            da = da.max(b.depth()) + 1;
            self.check_depth(da)?;
            a = self.binop(op, a, b)?;
        }
        self.depth -= 1;
        Ok(a)
    }

    fn e2(&mut self) -> Result<Ast, CalError> {
        let mut a = self.e3()?;
        let mut da = a.depth();
        while self.nextc == b'*' as i32 || self.nextc == b'/' as i32 {
            let op = if self.nextc == b'*' as i32 { Op::Mul } else { Op::Div };
            self.escan()?;
            let b = self.e3()?;
            da = da.max(b.depth()) + 1;
            self.check_depth(da)?;
            a = self.binop(op, a, b)?;
        }
        Ok(a)
    }

    fn e3(&mut self) -> Result<Ast, CalError> {
        let a = self.e4()?;
        if self.nextc != b'^' as i32 {
            return Ok(a);
        }
        self.escan()?;
        self.enter()?;
        let b = self.e3()?;
        self.depth -= 1;
        self.check_depth(a.depth().max(b.depth()) + 1)?;
        self.binop(Op::Pow, a, b)
    }

    fn e4(&mut self) -> Result<Ast, CalError> {
        if self.nextc == b'-' as i32 {
            self.escan()?;
            let e = self.e5()?;
            return Ok(match e {
                Ast::Num(n) => Ast::Num(-n),
                Ast::Neg(inner) => *inner,
                other => Ast::Neg(Box::new(other)),
            });
        }
        if self.nextc == b'+' as i32 {
            self.escan()?;
        }
        self.e5()
    }

    fn e5(&mut self) -> Result<Ast, CalError> {
        if self.nextc == b'(' as i32 {
            self.escan()?;
            let e = self.e1()?;
            if self.nextc != b')' as i32 {
                return Err(self.syntax("')' expected"));
            }
            self.escan()?;
            return Ok(e);
        }
        if self.nextc == b'$' as i32 {
            self.escan()?;
            let n = self.getinum()?;
            return Ok(Ast::Chan(n));
        }
        if is_alpha(self.nextc) || self.nextc == CNTXMARK as i32 {
            let nam = self.getname()?;
            let mut param = None;
            if let Some(ps) = &self.params {
                if let Some(i) = ps.iter().position(|p| *p == nam) {
                    param = Some(i as u16);
                }
            }
            if self.nextc == b'(' as i32 {
                let head = match param {
                    Some(i) => Head::Param(i),
                    None => Head::Slot(self.names.insert_ref(&nam)),
                };
                let mut args = Vec::new();
                loop {
                    self.escan()?;
                    args.push(self.e1()?);
                    if self.nextc != b',' as i32 {
                        break;
                    }
                }
                if self.nextc != b')' as i32 {
                    return Err(self.syntax("')' expected"));
                }
                self.escan()?;
                return self.reduce_call(head, args, &nam);
            }
            return Ok(match param {
                Some(i) => Ast::Param(i),
                None => {
                    let id = self.names.insert_ref(&nam);
                    if self.names.rconst {
                        if let Some(d) = &self.names.slots[id as usize].def {
                            if d.colon && d.params.is_none() {
                                if let Ast::Num(v) = d.body {
                                    return Ok(Ast::Num(v));
                                }
                            }
                        }
                    }
                    Ast::Var(id)
                }
            });
        }
        if is_digit(self.nextc) || self.nextc == b'.' as i32 {
            return Ok(Ast::Num(self.getnum()?));
        }
        Err(self.syntax("unexpected character"))
    }

    /// Parse-time reduction of library calls with constant arguments.
    fn reduce_call(&mut self, head: Head, args: Vec<Ast>, nam: &str) -> Result<Ast, CalError> {
        if self.names.rconst {
            if let Head::Slot(id) = head {
                let slot = &self.names.slots[id as usize];
                let masked = slot.def.as_ref().map(|d| d.params.is_some()).unwrap_or(false);
                if let (false, Some(lib)) = (masked, slot.lib) {
                    if lib.is_const() && args.iter().all(|a| matches!(a, Ast::Num(_))) {
                        let vals: Vec<f64> = args
                            .iter()
                            .map(|a| if let Ast::Num(v) = a { *v } else { 0.0 })
                            .collect();
                        return match lib_fns::eval_const(lib, &vals, self.names.mode) {
                            Ok(v) => Ok(Ast::Num(v)),
                            Err(lib_fns::ConstErr::TooFew) => {
                                Err(self.syntax(&format!("{nam}(): too few arguments")))
                            }
                            Err(_) => Err(self.syntax("bad constant expression")),
                        };
                    }
                }
            }
        }
        Ok(Ast::Call(head, args))
    }

    fn binop(&mut self, op: Op, a: Ast, b: Ast) -> Result<Ast, CalError> {
        if !self.names.rconst {
            return Ok(Ast::Bin(op, Box::new(a), Box::new(b)));
        }
        let mode = self.names.mode;
        match (op, &a, &b) {
            (Op::Add, Ast::Num(x), Ast::Num(y)) => return Ok(Ast::Num(x + y)),
            (Op::Sub, Ast::Num(x), Ast::Num(y)) => return Ok(Ast::Num(x - y)),
            (Op::Sub, _, Ast::Num(y)) => {
                return Ok(Ast::Bin(Op::Add, Box::new(a.clone()), Box::new(Ast::Num(-y))))
            }
            (Op::Mul, Ast::Num(x), Ast::Num(y)) => return Ok(Ast::Num(x * y)),
            (Op::Div, Ast::Num(x), Ast::Num(y)) => {
                if feq(*y, 0.0) {
                    return Err(self.syntax("bad constant expression"));
                }
                return Ok(Ast::Num(x / y));
            }
            (Op::Pow, Ast::Num(x), Ast::Num(y)) => {
                let r = x.powf(*y);
                if mode == MathMode::Checked && !r.is_finite() {
                    return Err(self.syntax("bad constant expression"));
                }
                return Ok(Ast::Num(r));
            }
            _ => {}
        }
        // Radiance 6.0a was built so that `x == c` holds for NaN x: see feq()
        match op {
            Op::Mul | Op::Div => {
                if let Ast::Num(y) = b {
                    if op == Op::Div {
                        if feq(y, 0.0) {
                            return Err(self.syntax("divide by zero constant"));
                        }
                        return Ok(Ast::Bin(Op::Mul, Box::new(a), Box::new(Ast::Num(1.0 / y))));
                    } else if feq(y, 0.0) {
                        return Ok(Ast::Num(y));
                    }
                } else if let Ast::Num(x) = a {
                    if feq(x, 0.0) {
                        return Ok(Ast::Num(x));
                    }
                }
            }
            Op::Pow => {
                if let Ast::Num(x) = a {
                    if feq(x, 0.0) {
                        return Ok(Ast::Num(x));
                    }
                }
                let b1 = matches!(b, Ast::Num(y) if feq(y, 0.0));
                let a1 = matches!(a, Ast::Num(x) if feq(x, 1.0));
                if b1 || a1 {
                    return Ok(Ast::Num(1.0));
                }
                if let Ast::Num(y) = b {
                    if feq(y, 1.0) {
                        return Ok(a);
                    }
                }
            }
            _ => {}
        }
        Ok(Ast::Bin(op, Box::new(a), Box::new(b)))
    }

    fn statement(&mut self) -> Result<(), CalError> {
        if self.nextc == b';' as i32 {
            self.escan()?;
            return Ok(());
        }
        if self.names.outchan && self.nextc == b'$' as i32 {
            self.escan()?;
            let ch = self.getinum()?;
            if self.nextc != b'=' as i32 {
                return Err(self.syntax("'=' expected"));
            }
            self.escan()?;
            let e = self.e1()?;
            let oc = &mut self.names.outchans;
            match oc.iter().position(|o| o.chan >= ch) {
                Some(i) if oc[i].chan == ch => oc[i].expr = Arc::new(e),
                Some(i) => oc.insert(i, OutChan { chan: ch, expr: Arc::new(e) }),
                None => oc.push(OutChan { chan: ch, expr: Arc::new(e) }),
            }
        } else {
            self.definition()?;
        }
        if self.nextc != EOF {
            if self.nextc != b';' as i32 {
                return Err(self.syntax("';' expected"));
            }
            self.escan()?;
        }
        Ok(())
    }

    fn definition(&mut self) -> Result<(), CalError> {
        if !is_alpha(self.nextc) && self.nextc != CNTXMARK as i32 {
            return Err(self.syntax("illegal variable name"));
        }
        let line = self.line;
        let name = self.getname()?;
        let mut params = None;
        if self.nextc == b'(' as i32 {
            let mut ps = Vec::new();
            loop {
                self.escan()?;
                if !is_alpha(self.nextc) {
                    return Err(self.syntax("illegal parameter name"));
                }
                let p = self.getname()?;
                if p.contains('`') {
                    return Err(self.syntax("illegal parameter name"));
                }
                ps.push(p);
                if self.nextc != b',' as i32 {
                    break;
                }
            }
            if self.nextc != b')' as i32 {
                return Err(self.syntax("')' expected"));
            }
            self.escan()?;
            params = Some(ps);
        }
        if self.nextc != b'=' as i32 && self.nextc != b':' as i32 {
            return Err(self.syntax("'=' or ':' expected"));
        }
        let colon = self.nextc == b':' as i32;
        self.escan()?;
        self.params = params.clone();
        let body = self.e1();
        self.params = None;
        let body = body?;
        let np = params.as_ref().map(|p| p.len()).unwrap_or(0);
        let mut val_used = vec![false; np];
        let mut fn_used = vec![false; np];
        param_usage(&body, &mut val_used, &mut fn_used);
        let origin =
            if self.origin.is_empty() { format!("line {line}") } else { format!("{}, line {line}", self.origin) };
        self.names.set_def(&name, Def { colon, params, body, val_used, fn_used, origin });
        Ok(())
    }
}

fn param_usage(a: &Ast, val: &mut [bool], fun: &mut [bool]) {
    match a {
        Ast::Param(i) => {
            if let Some(v) = val.get_mut(*i as usize) {
                *v = true
            }
        }
        Ast::Call(h, args) => {
            if let Head::Param(i) = h {
                if let Some(v) = fun.get_mut(*i as usize) {
                    *v = true
                }
            }
            for x in args {
                param_usage(x, val, fun);
            }
        }
        Ast::Neg(x) => param_usage(x, val, fun),
        Ast::Bin(_, x, y) => {
            param_usage(x, val, fun);
            param_usage(y, val, fun);
        }
        _ => {}
    }
}

/// Equality as the Radiance 6.0a binaries evaluate it (NaN compares equal).
fn feq(x: f64, c: f64) -> bool {
    x == c || x.is_nan()
}
