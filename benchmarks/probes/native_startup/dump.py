"""Run in a numba process (cwd /work/wt/merge12, NUMBA_CACHE_DIR pointing at a fresh dir so numba compiles
and the IR is inspectable). Writes to this script's directory:
  cb.ll                 the LLVM IR of the cfuncs (residual, jacobian, root, rows) linked into one module
  cb.numba.o            that module as numba's JIT target machine emits it (static relocation: for MCJIT)
  cb.pic.o              the same IR compiled position-independent (for a shared library)
  meta.json             the cfunc symbol names, the undefined symbols, the sources' hash
  scene.npz             vhb_sine's packed solver inputs (the _UserData arrays, y0, yp0, tolerances) and the
                        compiled path's reference result (t, y of every row, IDA's counters)
"""
import hashlib, json, os, re, sys, time
import numpy as np
import llvmlite.binding as llvm
from numba import carray, cfunc, types

OUT = os.path.dirname(os.path.abspath(__file__))
from dynsim import kernel as K, ida_direct as D, builtin
from numba.extending import intrinsic

def _ptr_intrinsic(ty):
    @intrinsic
    def cast(typingctx, addr):
        sig = types.CPointer(ty)(types.int64)
        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], context.get_value_type(signature.return_type))
        return sig, codegen
    return cast
D._as_f8, D._as_i8 = _ptr_intrinsic(types.float64), _ptr_intrinsic(types.int64)
from dynsim.simulation import Simulation

t0 = time.perf_counter()
res_cb, jac_cb, root_cb = K.ida_callbacks()
print("ida_callbacks built", round(time.perf_counter() - t0, 2), "s")

# a C-ABI twin of kernel.rows (system.rhs / consistent_derivative call it from Python at start and restarts)
rows_sig = types.int32(types.float64, types.CPointer(types.float64), types.float64, types.float64,
                       types.float64, types.float64, types.float64, types.CPointer(types.float64), types.int64,
                       types.CPointer(types.float64), types.int64, types.CPointer(types.float64), types.int64)

@cfunc(rows_sig)
def rows_cb(t, y_, vs, vs_rate, lam_p, dlam_p, lam_max, P_, nP, B_, nK, f_, n):
    y = carray(y_, n)
    f = carray(f_, n)
    P = carray(P_, nP)
    B = carray(B_, (nK, 3))
    failed = False
    try:
        K.rows(t, y, vs, vs_rate, lam_p, dlam_p, lam_max, P, B, f)
    except Exception:  # noqa: BLE001
        failed = True
    return -1 if failed else 0

# a C-ABI twin of ida_direct._drive_steps (the compiled IDA_ONE_STEP loop): its arrays and sizes through one
# int64 table (addresses as int64), the stop time as a double
DR = dict(FN=0, MEM=1, VY=2, VYP=3, TRET=4, YS=5, YPS=6, OUTS=7, OY=8, OYP=9, OLAM=10, FT=11, FY=12, FYP=13,
          FLAM=14, FIDX=15, IV=16, FV=17, RECENT=18, SCAL=19, IL=20, HOOK=21, KEEP=22, N=23, L=24, CAP=25, R=26)
N_DR = 27
drive_sig = types.int64(types.CPointer(types.int64), types.float64)
f8p, i8p = types.CPointer(types.float64), types.CPointer(types.int64)

@cfunc(drive_sig)
def drive_steps_cb(tab_, b):
    tab = carray(tab_, N_DR)
    n, L, cap, R = tab[23], tab[24], tab[25], tab[26]
    fn = carray(D._as_i8(tab[0]), 2)
    tret = carray(D._as_f8(tab[4]), 2)
    ys, yps = carray(D._as_f8(tab[5]), n), carray(D._as_f8(tab[6]), n)
    outs = carray(D._as_f8(tab[7]), L)
    oy, oyp = carray(D._as_f8(tab[8]), (L, n)), carray(D._as_f8(tab[9]), (L, n))
    olam = carray(D._as_f8(tab[10]), L)
    ft, fy, fyp = carray(D._as_f8(tab[11]), cap), carray(D._as_f8(tab[12]), (cap, n)), carray(D._as_f8(tab[13]), (cap, n))
    flam, fidx = carray(D._as_f8(tab[14]), cap), carray(D._as_i8(tab[15]), cap)
    iv, fv = carray(D._as_i8(tab[16]), 8), carray(D._as_f8(tab[17]), 3)
    recent, scal = carray(D._as_f8(tab[18]), R), carray(D._as_f8(tab[19]), K.N_SCAL)
    return D._drive_steps(fn, tab[1], b, tab[2], tab[3], tret, ys, yps, outs, oy, oyp, olam, ft, fy, fyp, flam, fidx,
                          iv, fv, recent, scal, tab[20], tab[21] != 0, tab[22] != 0)

cbs = dict(residual=res_cb, jacobian=jac_cb, root=root_cb, rows=rows_cb, drive_steps=drive_steps_cb)
# one module: link the four libraries' final modules (the linkonce helpers they share merge)
mod = None
for name, cb in cbs.items():
    m = llvm.parse_assembly(cb._library.get_llvm_str())
    if mod is None:
        mod = m
    else:
        mod.link_in(m)
mod.verify()
ir = str(mod)
open(OUT + "/cb.ll", "w").write(ir)
tm_numba = res_cb._library._codegen._tm
open(OUT + "/cb.numba.o", "wb").write(tm_numba.emit_object(mod))
target = llvm.Target.from_default_triple()
tm_pic = target.create_target_machine(cpu=llvm.get_host_cpu_name(), features=llvm.get_host_cpu_features().flatten(),
                                      opt=3, reloc="pic", codemodel="default")
open(OUT + "/cb.pic.o", "wb").write(tm_pic.emit_object(llvm.parse_assembly(ir)))
undef = sorted(set(re.findall(r"^declare [^@]*@([\w.$]+)\(", ir, re.M)))  # the external symbols
src = hashlib.sha256(open(K.__file__, "rb").read()).hexdigest()
meta = dict(symbols={k: cb.native_name for k, cb in cbs.items()}, declared=undef, kernel_sha256=src,
            cpu=llvm.get_host_cpu_name(), features=llvm.get_host_cpu_features().flatten(),
            numba=__import__("numba").__version__, llvmlite=__import__("llvmlite").__version__,
            triple=llvm.get_default_triple())
json.dump(meta, open(OUT + "/meta.json", "w"), indent=1)

# -- vhb_sine's solver inputs, captured as Simulation.run hands them to ida_direct ---------------------------
cap = {}
orig_init = D._Solver.__init__
def spy_init(self, system, tol, storage, max_order, max_step, first_step, events, directions, pull_in_stretch=None):
    orig_init(self, system, tol, storage, max_order, max_step, first_step, events, directions, pull_in_stretch)
    cap.setdefault("solver", (self, system, tol, storage, max_order, max_step, first_step, directions))
D._Solver.__init__ = spy_init
orig_start = D._Solver.start
def spy_start(self, t0, y0, yp0):
    cap.setdefault("starts", []).append((t0, np.array(y0), np.array(yp0)))
    return orig_start(self, t0, y0, yp0)
D._Solver.start = spy_start
orig_integrate = D.integrate
def spy_integrate(system, t_end, tol, **kw):
    cap["call"] = (t_end, {k: v for k, v in kw.items() if k in ("storage", "output_times", "max_outputs")})
    sol = orig_integrate(system, t_end, tol, **kw)
    cap["sol"] = sol
    return sol
D.integrate = spy_integrate
sim = Simulation(builtin.load("vhb_sine"))
res = sim.run()
solver, system, tol, storage, max_order, max_step, first_step, directions = cap["solver"]
ud = solver.ud
sol = cap["sol"]
t_end, kw = cap["call"]
print("run: storage", storage, "t_end", t_end, "kw", {k: (None if v is None else np.shape(v)) for k, v in kw.items()},
      "starts", [s[0] for s in cap["starts"]], "stats", sol.stats, "events", directions)
np.savez(OUT + "/scene.npz", dims=ud.dims, scal0=ud.scal, P=ud.P, B=ud.B, mass=ud.mass, S=ud.S, rows=ud.rows,
         cols=ud.cols, keep=ud.keep, pwl_t=ud.pwl_t, pwl_v=ud.pwl_v, atol=np.broadcast_to(tol.atol, (system.n,)),
         rtol=tol.rtol, algebraic=np.array(system.algebraic_idx, int), n=system.n,
         y0=cap["starts"][0][1], yp0=cap["starts"][0][2], t_end=t_end, max_order=max_order, max_step=max_step,
         first_step=first_step, directions=np.array(directions, np.int32), ref_t=sol.t, ref_y=sol.y,
         ref_steps=sol.stats["steps"], ref_res=sol.stats["residual_evaluations"],
         ref_jac=sol.stats["jacobian_evaluations"], n_starts=len(cap["starts"]), lam0=system.lam0, iL=system.iL,
         lam_max0=system.lam_max)
print("declared externals:", undef)
