"""Per-pair motion errors of predicted 5-frame snippets against their ground truth.

Usage: .venv/bin/python scripts/pose_errors.py RUN/eval/pose [...]
(any folder with XX/pred_snippets and XX/gt_snippets, as `repro eval pose` writes them).

For every pair of every snippet whose ground-truth steps are all >= 0.3 m it prints, per sequence:
heading error (direction of travel in the x-z plane, predicted minus true, degrees), yaw error (rotation
about the camera's y axis, degrees), and the in-snippet speed error (RMS of each pair's length ratio to
the truth, divided by its snippet's mean ratio, minus 1: what the snippet ATE's one scale cannot absorb).
The "cv" line scores the sequence's own mean ground-truth pair the same way (an optimistic constant
velocity, for reference).
"""
import sys, os, glob, numpy as np
def quat2mat(q):
    x,y,z,w=q; n=np.sqrt(x*x+y*y+z*z+w*w); x,y,z,w=x/n,y/n,z/n,w/n
    return np.array([[1-2*(y*y+z*z),2*(x*y-z*w),2*(x*z+y*w)],[2*(x*y+z*w),1-2*(x*x+z*z),2*(y*z-x*w)],[2*(x*z-y*w),2*(y*z+x*w),1-2*(x*x+y*y)]])
def read(p):
    a=np.loadtxt(p); Ts=[]
    for r in a:
        T=np.eye(4); T[:3,:3]=quat2mat(r[4:8]); T[:3,3]=r[1:4]; Ts.append(T)
    return Ts
def pairs(Ts): return [np.linalg.inv(Ts[i])@Ts[i+1] for i in range(len(Ts)-1)]
ry=lambda R: np.degrees(np.arctan2(R[0,2],R[2,2]))
head=lambda t: np.degrees(np.arctan2(t[0],t[2]))
def stats(P,G):
    h=[];yaw=[];sp=[]
    for ps,gs in zip(P,G):
        n=[np.linalg.norm(g[:3,3]) for g in gs]
        if min(n)<0.3: continue
        r=np.array([np.linalg.norm(p[:3,3]) for p in ps])/np.array(n)
        sp+=list(r/r.mean()-1)
        for p,g in zip(ps,gs):
            h.append(head(p[:3,3])-head(g[:3,3])); yaw.append(ry(p[:3,:3])-ry(g[:3,:3]))
    h,yaw,sp=map(np.array,(h,yaw,sp))
    return f"heading {h.mean():+.2f}±{h.std():.2f}° yaw {yaw.mean():+.3f}±{yaw.std():.3f}° in-snippet speed {np.sqrt((sp**2).mean()):.3f}"
for d in sys.argv[1:]:
    for seq in sorted(glob.glob(os.path.join(d,'*/pred_snippets'))):
        fs=sorted(os.listdir(seq))
        P=[pairs(read(os.path.join(seq,f))) for f in fs]
        G=[pairs(read(os.path.join(seq,'..','gt_snippets',f))) for f in fs]
        allg=[g for gs in G for g in gs]
        # constant velocity: the sequence's own mean GT pair (an optimistic reference)
        t=np.mean([g[:3,3] for g in allg],0); yawm=np.mean([ry(g[:3,:3]) for g in allg])
        c=np.eye(4); a=np.radians(yawm); c[:3,:3]=[[np.cos(a),0,np.sin(a)],[0,1,0],[-np.sin(a),0,np.cos(a)]]; c[:3,3]=t
        C=[[c]*len(gs) for gs in G]
        print(f"{seq.split('/')[-2]}: net  {stats(P,G)}\n    cv   {stats(C,G)}")
