"""Count, per assemble episode recorded in a database: where it stopped, the places that
knocked a part out, and deliver's outcome."""
import json, subprocess, sys, collections, re
db = sys.argv[1]
exe = sys.argv[2] if len(sys.argv) > 2 else "/work/wt/v4/.venv/bin/selfassess"
out = subprocess.run([exe, "experience", "export", "--db", db], capture_output=True, text=True, check=True).stdout
recs = [json.loads(l) for l in out.splitlines() if l.strip()]
eps = collections.defaultdict(list)
for r in recs: eps[r["episode"]].append(r)
def ins(atoms): return {re.match(r"in\((\w+),", a).group(1) for a in atoms if a.startswith("in(")}
places = knocked = 0; knocks = collections.Counter(); deliv = collections.Counter(); placefail = collections.Counter()
reached = 0; done = 0; deliver_spilled_own = 0
for e, rs in sorted(eps.items()):
    rs.sort(key=lambda r: r["time"])
    line = []
    for r in rs:
        if r["action"] == "place":
            places += 1
            p = r["args"][1]
            lost = ins(r["before"]) - ins(r["after"])
            if p not in ins(r["after"]): placefail[p] += 1; line.append(f"place({p}) missed")
            if lost:
                knocked += 1; knocks[(p, tuple(sorted(lost)))] += 1; line.append(f"place({p}) knocked out {sorted(lost)}")
        if r["action"] == "deliver":
            reached += 1
            a = set(r["after"]); b = set(r["before"])
            lost = ins(r["before"]) - ins(r["after"])
            ok = "on(caddy, inspection)" in a and "at(robot, inspection)" in a and "spilled(caddy)" not in a
            if ok: kind = "success"
            elif "spilled(caddy)" in b: kind = "spilled before it began"
            elif "spilled(caddy)" in a: kind = f"spilled by deliver {sorted(lost)}"
            elif "at(robot, inspection)" not in a: kind = "not at inspection"
            else: kind = "caddy off table"
            deliv[kind] += 1; line.append(f"deliver: {kind} (before: {len(ins(r['before']))} in)")
    last = rs[-1]
    print(e[-5:], f"{len(rs):3d} obs, last {last['action']}({', '.join(last['args'][1:])}):", "; ".join(line))
print(f"\nepisodes {len(eps)}; places {places}, missed {sum(placefail.values())} {dict(placefail)}; places that knocked a part out {knocked}: {dict(knocks)}")
print(f"deliver reached {reached}: {dict(deliv)}")
