"""step-map.py OUT_DIR: the 5 in step (scenarios/step-5in.toml) written as an elevation map of 1 cm
cells (OUT_DIR/step-map.asc, an ESRI ASCII grid sampled at cell centres) and OUT_DIR/step-map.toml,
the scenario with its [[terrain.step]] replaced by that [terrain.map]; paths made absolute."""
import os, re, sys, tomllib

root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
out = sys.argv[1]
os.makedirs(out, exist_ok=True)
src = os.path.join(root, "scenarios/step-5in.toml")
text = open(src).read()
step = tomllib.loads(text)["terrain"]["step"][0]
cell, x0, x1, y0, y1 = 0.01, -0.5, 1.5, -0.5, 0.5
nc, nr = round((x1 - x0) / cell), round((y1 - y0) / cell)
row = " ".join(f"{(step['rise'] if x0 + (c + 0.5) * cell >= step['at'] else 0.0):.4f}" for c in range(nc))
with open(os.path.join(out, "step-map.asc"), "w") as f:
    f.write(f"ncols {nc}\nnrows {nr}\nxllcorner {x0}\nyllcorner {y0}\ncellsize {cell}\nNODATA_value -9999\n")
    f.write("\n".join([row] * nr) + "\n")
keep, skip = [], False
for line in text.split("\n"):
    h = re.match(r"\s*\[\[?([^\]]+)\]\]?", line)
    if h:
        skip = h.group(1).strip() == "terrain.step"
    if not skip:
        keep.append(line)
t = "\n".join(keep).replace('"../robots/', '"' + os.path.join(root, "robots") + "/")
t += f'\n[terrain.map]\nfile = "{os.path.abspath(os.path.join(out, "step-map.asc"))}"\n'
open(os.path.join(out, "step-map.toml"), "w").write(t)
