import glob,re,collections,math
rows=collections.defaultdict(list)
for f in sorted(glob.glob('/tmp/mapr/out/d*-s*.txt')):
    t=open(f).read()
    m=re.search(r'RMS pos err ([\d.]+) m, RMS pos 1-sigma \(sqrt trace\) ([\d.]+)',t)
    b=re.search(r'velocity ([\d.]+), position ([\d.]+), attitude ([\d.]+)',t)
    a=re.findall(r'distinct ancestors\s+(\d+) s back: mean\s+([\d.]+)',t)
    if not m or not b: continue
    key=re.sub(r'-s\d+\.txt$','',f.split('/')[-1])
    rows[key].append((float(m[1]),float(m[2]),float(b[1]),float(b[2]),float(b[3]),float(a[0][1]),float(a[1][1])))
print('| run | seeds | RMS pos err (m) | RMS 1-sigma (m) | NEES vel | NEES pos | NEES att | anc 1 s | anc 10 s |')
print('|---|---:|---:|---:|---:|---:|---:|---:|---:|')
for k,v in rows.items():
    n=len(v)
    e=math.sqrt(sum(x[0]**2 for x in v)/n)
    mean=lambda i: sum(x[i] for x in v)/n
    print(f'| {k} | {n} | {e:.3f} | {mean(1):.3f} | {mean(2):.2f} | {mean(3):.1f} | {mean(4):.2f} | {mean(5):.1f} | {mean(6):.1f} |')
