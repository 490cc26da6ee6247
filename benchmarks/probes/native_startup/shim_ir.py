"""shim.c's forwarding functions written as LLVM IR and compiled by llvmlite (PIC), so that linking the
library needs only a linker (binutils' ld), no C compiler: python shim_ir.py && ld -shared ..."""
import llvmlite.binding as llvm
from llvmlite import ir
from load_so import SHIM_ORDER
i8p, i32, i64, i8, dbl, void = ir.IntType(8).as_pointer(), ir.IntType(32), ir.IntType(64), ir.IntType(8), ir.DoubleType(), ir.VoidType()
SIG = {"numba_do_raise": (i32, [i8p]), "numba_unpickle": (i8p, [i8p, i32, i8p]),
       "numba_runtime_build_excinfo_struct": (i8p, [i8p, i8p]), "numba_gil_ensure": (void, [i8p]),
       "numba_gil_release": (void, [i8p]), "numba_xxdot": (i32, [i8, i8, i64, i8p, i8p, i8p]),
       "NRT_Allocate": (i8p, [i64]), "NRT_Free": (void, [i8p]), "NRT_MemInfo_alloc": (i8p, [i64]),
       "NRT_MemInfo_alloc_aligned": (i8p, [i64, i32]), "NRT_MemInfo_call_dtor": (void, [i8p])}
m = ir.Module("shim")
m.triple = llvm.get_default_triple()
table = ir.GlobalVariable(m, ir.ArrayType(i8p, len(SHIM_ORDER)), "dynsim_numba_helpers")
table.initializer = ir.Constant(ir.ArrayType(i8p, len(SHIM_ORDER)), None)
for k, name in enumerate(SHIM_ORDER):
    ret, args = SIG[name]
    fnty = ir.FunctionType(ret, args)
    f = ir.Function(m, fnty, name)
    b = ir.IRBuilder(f.append_basic_block())
    p = b.load(b.gep(table, [ir.Constant(i32, 0), ir.Constant(i32, k)]))
    out = b.call(b.bitcast(p, fnty.as_pointer()), f.args, tail=True)
    b.ret_void() if ret is void else b.ret(out)
llvm.initialize_native_target(); llvm.initialize_native_asmprinter()
tm = llvm.Target.from_default_triple().create_target_machine(reloc="pic", codemodel="default", opt=2)
mod = llvm.parse_assembly(str(m)); mod.verify()
open("shim_ir.o", "wb").write(tm.emit_object(mod))
print("wrote shim_ir.o")
