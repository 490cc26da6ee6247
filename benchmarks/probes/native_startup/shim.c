/* The numba runtime functions that numba's compiled code calls, forwarded to numba's own implementations
   (numba/_helperlib and numba/core/runtime/_nrt_python, whose symbols are not exported): the loader fills
   dynsim_numba_helpers[] with their addresses (their modules' c_helpers) before the first call. */
#include <stddef.h>
#include <stdint.h>
enum { H_DO_RAISE, H_UNPICKLE, H_EXCINFO, H_GIL_ENSURE, H_GIL_RELEASE, H_XXDOT, H_ALLOCATE, H_FREE,
       H_MI_ALLOC, H_MI_ALLOC_ALIGNED, H_MI_CALL_DTOR, H_COUNT };
void *dynsim_numba_helpers[H_COUNT];
#define F(i, T) ((T)dynsim_numba_helpers[i])
int numba_do_raise(void *exc) { return F(H_DO_RAISE, int (*)(void *))(exc); }
void *numba_unpickle(const char *d, int n, const char *h) { return F(H_UNPICKLE, void *(*)(const char *, int, const char *))(d, n, h); }
void *numba_runtime_build_excinfo_struct(void *a, void *b) { return F(H_EXCINFO, void *(*)(void *, void *))(a, b); }
void numba_gil_ensure(void *s) { F(H_GIL_ENSURE, void (*)(void *))(s); }
void numba_gil_release(void *s) { F(H_GIL_RELEASE, void (*)(void *))(s); }
int numba_xxdot(char k, char c, ptrdiff_t n, void *x, void *y, void *r) { return F(H_XXDOT, int (*)(char, char, ptrdiff_t, void *, void *, void *))(k, c, n, x, y, r); }
void *NRT_Allocate(size_t n) { return F(H_ALLOCATE, void *(*)(size_t))(n); }
void NRT_Free(void *p) { F(H_FREE, void (*)(void *))(p); }
void *NRT_MemInfo_alloc(size_t n) { return F(H_MI_ALLOC, void *(*)(size_t))(n); }
void *NRT_MemInfo_alloc_aligned(size_t n, unsigned a) { return F(H_MI_ALLOC_ALIGNED, void *(*)(size_t, unsigned))(n, a); }
void NRT_MemInfo_call_dtor(void *mi) { F(H_MI_CALL_DTOR, void (*)(void *))(mi); }
