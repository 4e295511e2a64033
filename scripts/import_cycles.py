#!/usr/bin/env python3
"""Import cycles between psac's top-level modules: `python3 scripts/import_cycles.py`.

Reads every src/**/*.rs outside `#[cfg(test)]` and comments, collects the `crate::X` paths each
top-level module (src/X.rs or src/X/) uses, prints the module graph and then `CYCLES: [...]`,
the pairs that reach each other (empty when the modules stack in layers). Exits 1 on a cycle.
"""
import os
import re
import sys
root=os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'src')
mods={}
def top(path):
    rel=os.path.relpath(path,root)
    t=rel.split('/')[0]
    return t[:-3] if t.endswith('.rs') else t
deps={}
for dp,_,fs in os.walk(root):
    for f in fs:
        if not f.endswith('.rs'): continue
        p=os.path.join(dp,f); m=top(p)
        if m in ('lib','main'): continue
        intest=False
        for line in open(p):
            l=line.strip()
            if l.startswith('//'): continue
            if l.startswith('#[cfg(test)]'): intest=True
            if intest: continue
            for x in re.findall(r'crate::(\w+)',l):
                if x!=m: deps.setdefault(m,set()).add(x)
            # super:: at top-level file is crate
for m in sorted(deps): print(m,'->',sorted(deps[m]))
# cycles
def reach(a,b,seen=None):
    seen=seen or set()
    for x in deps.get(a,()):
        if x==b: return True
        if x not in seen:
            seen.add(x)
            if reach(x,b,seen): return True
    return False
cyc=[(a,b) for a in deps for b in deps[a] if reach(b,a)]
print('CYCLES:', cyc)
sys.exit(1 if cyc else 0)
