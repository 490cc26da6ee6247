def _deco(*a, **k):
    if a and callable(a[0]) and not k and len(a) == 1:
        return a[0]
    return lambda f: f
intrinsic = overload = register_jitable = _deco
