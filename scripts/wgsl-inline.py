#!/usr/bin/env python3
"""Size of a WGSL kernel once every function call is inlined (what GPU drivers do, and what
their compile time follows): per entry point, and the functions that contribute most.
  CANDELA_GPU_DUMP=/tmp/k.wgsl candela rtrace -g+ ... ; scripts/wgsl-inline.py /tmp/k.wgsl [TOP]"""
import re, sys
from functools import lru_cache

src = open(sys.argv[1]).read()
top = int(sys.argv[2]) if len(sys.argv) > 2 else 15
fns, entries = {}, []
# top-level functions: "fn name(" at line start (after attributes), body by brace matching
for m in re.finditer(r'^(@[^\n]*\n)*\s*fn\s+(\w+)\s*\(', src, re.M):
    name = m.group(2)
    i = src.index('{', m.end())
    depth, j = 0, i
    while True:
        c = src[j]
        if c == '{': depth += 1
        elif c == '}':
            depth -= 1
            if depth == 0: break
        j += 1
    body = src[i:j + 1]
    fns[name] = body
    if m.group(0).lstrip().startswith('@compute') or '@compute' in (m.group(1) or ''):
        entries.append(name)
call = re.compile(r'\b(\w+)\s*\(')
calls = {f: [c for c in call.findall(b) if c in fns and c != f] for f, b in fns.items()}
own = {f: b.count('\n') + 1 for f, b in fns.items()}

@lru_cache(None)
def size(f):
    return own[f] + sum(size(c) for c in calls[f])

# contribution of each function to the entry points' inlined size: own lines x times inlined
@lru_cache(None)
def times(f, root):
    if f == root: return 1
    return sum(times(g, root) * calls[g].count(f) for g in fns if f in calls[g])

for e in entries or [max(fns, key=size)]:
    print(f"{e}: {size(e)} lines inlined ({own[e]} own)")
    contrib = sorted(((own[f] * times(f, e), f, times(f, e)) for f in fns if f != e), reverse=True)[:top]
    for lines, f, n in contrib:
        if lines: print(f"  {f:<40} x{n:<6} {lines:>8} lines ({own[f]} each)")
