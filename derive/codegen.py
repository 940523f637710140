"""CasADi code generation: SymPy expressions → CasADi SX → embedded C.

All precision handling lives in :func:`portable_c`, the one place that turns
CasADi's C into code that is exact double *or* true single precision
depending on ``USPS_SINGLE_PRECISION`` (see ``templates/usps_real.h.j2``).
"""

from __future__ import annotations

import collections
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import sympy as sp

from derive import provenance
from derive.types import SX, Function, Sym

# --- SymPy → CasADi ------------------------------------------------------------------

_UNARY = {
    sp.sin: ca.sin, sp.cos: ca.cos, sp.tan: ca.tan, sp.asin: ca.asin, sp.acos: ca.acos,
    sp.atan: ca.atan, sp.tanh: ca.tanh, sp.exp: ca.exp, sp.log: ca.log, sp.Abs: ca.fabs,
    sp.sign: ca.sign,
}


def reciprocal(x: SX) -> SX:
    """1/x that later products keep as a multiplication.

    CasADi rewrites a*(1/x) into a/x, so every use of a shared denominator would cost a division;
    0.5*(2/x) is exactly 1/x in binary floating point and is not rewritten.
    """
    return 0.5 * (2 / x)


class SympyToCasadi:
    """Structural conversion with memoisation, so equal SymPy sub-trees become one SX node."""

    def __init__(self, mapping: dict) -> None:
        self.memo = dict(mapping)

    def __call__(self, expr: Sym) -> SX:
        if isinstance(expr, sp.MatrixBase):
            return ca.vertcat(*[ca.horzcat(*[self(expr[i, j]) for j in range(expr.cols)])
                                for i in range(expr.rows)])
        expr = sp.sympify(expr)
        hit = self.memo.get(expr)
        if hit is not None:
            return hit
        out = self._convert(expr)
        self.memo[expr] = out
        return out

    def _convert(self, e: Sym) -> SX:
        if e.is_Integer or e.is_Float:
            return ca.SX(float(e))
        if e.is_Rational:
            return ca.SX(float(e.p) / float(e.q))
        if e.is_Symbol:
            raise KeyError(f"symbol {e} has no CasADi input")
        if e.is_Add:
            terms = [self(a) for a in e.args]
            out = terms[0]
            for term in terms[1:]:
                out = out + term
            return out
        if e.is_Mul:
            factors = [self(a) for a in e.args]
            out = factors[0]
            for factor in factors[1:]:
                out = out * factor
            return out
        if e.is_Pow:
            base, exponent = e.args
            b = self(base)
            if exponent == 2:
                return b * b
            if exponent == -1:
                return reciprocal(b)
            if exponent == sp.Rational(1, 2):
                return ca.sqrt(b)
            if exponent.is_Integer and 0 < exponent <= 4:
                out = b
                for _ in range(int(exponent) - 1):
                    out = out * b
                return out
            if exponent.is_Integer and -4 <= exponent < 0:
                r = self(base ** -1)
                out = r
                for _ in range(int(-exponent) - 1):
                    out = out * r
                return out
            return b ** self(exponent)
        if e.func in _UNARY:
            return _UNARY[e.func](self(e.args[0]))
        raise TypeError(f"no CasADi conversion for {e.func}: {e}")


# --- op counts -----------------------------------------------------------------------

_OP_CLASSES = {
    "add": {ca.OP_ADD, ca.OP_SUB, ca.OP_NEG},
    "mul": {ca.OP_MUL, ca.OP_SQ, ca.OP_TWICE},
    "div": {ca.OP_DIV, ca.OP_INV},
    "sqrt": {ca.OP_SQRT},
    "trig": {ca.OP_SIN, ca.OP_COS, ca.OP_TAN, ca.OP_ASIN, ca.OP_ACOS, ca.OP_ATAN, ca.OP_ATAN2},
    "other": {ca.OP_TANH, ca.OP_EXP, ca.OP_LOG, ca.OP_POW, ca.OP_CONSTPOW, ca.OP_FABS, ca.OP_SIGN,
              ca.OP_FMIN, ca.OP_FMAX, ca.OP_IF_ELSE_ZERO, ca.OP_LT, ca.OP_LE, ca.OP_EQ, ca.OP_NE, ca.OP_NOT,
              ca.OP_AND, ca.OP_OR, ca.OP_COPYSIGN},
}


def op_counts(f: Function) -> dict[str, int]:
    """Arithmetic operations of an SX function by class (inputs, outputs and constants excluded)."""
    counts = {k: 0 for k in _OP_CLASSES}
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        for name, ops in _OP_CLASSES.items():
            if op in ops:
                counts[name] += 1
                break
    counts["total"] = sum(counts.values())
    return counts


def describe_ops(counts: dict[str, int]) -> str:
    parts = ", ".join(f"{counts[k]} {k}" for k in _OP_CLASSES if counts[k])
    return f"{counts['total']} ops ({parts})"


# --- C emission ----------------------------------------------------------------------

_MATH = ("sin", "cos", "tan", "asin", "acos", "atan2", "atan", "tanh", "exp", "log", "sqrt", "pow",
         "fabs", "fmin", "fmax", "copysign", "floor", "ceil", "expm1")
_MATH_RE = re.compile(r"(?<![\w.])(" + "|".join(_MATH) + r")\(")
# CasADi prints constants as 1.5000000000000000e+00, 2., 0.
_LITERAL_RE = re.compile(r"(?<![\w.])(\d+\.\d*(?:[eE][+-]?\d+)?)(?![\w.])")
_WORK_SIGNATURE = "(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem)"


_PRE_C99_RE = re.compile(r"/\* Pre-c99 compatibility \*/\n#if __STDC_VERSION__ < 199901L\n.*?\n#else\n(.*?)\n#endif\n",
                         re.S)


def portable_c(code: str) -> str:
    """CasADi C → code whose precision is set by usps_real.h (the one precision switch).

    * floating literals become USPS_R(x), which appends the f suffix in single precision;
    * libm calls become usps_sin, usps_sqrt, …, which map to sinf, sqrtf, … there;
    * unused CasADi calling-convention arguments are cast to void (-Wextra clean);
    * CasADi's small helpers become static (no extra global symbols);
    * CasADi's one reserved macro name (_CASADI_...) is renamed;
    * CasADi's pre-C99 fallbacks are dropped (C99 is the contract).
    """
    # identifiers with a leading underscore and a capital are reserved in C and C++
    code = code.replace("_CASADI_NAMESPACE_CONCAT", "USPS_CASADI_NAMESPACE_CONCAT")
    # the generated C is C99: CasADi's pre-C99 branch only tests an undefined macro in C++ (-Wundef)
    code = _PRE_C99_RE.sub(r"\1\n", code)
    out = []
    for line in code.splitlines():
        stripped = line.lstrip()
        if not (stripped.startswith("/*") or stripped.startswith("*") or stripped.startswith("#")):
            line = _LITERAL_RE.sub(r"USPS_R(\1)", line)
            line = _MATH_RE.sub(r"usps_\1(", line)
        if line.startswith("casadi_real casadi_"):
            line = "static " + line
        out.append(line)
        if line.endswith(_WORK_SIGNATURE + " {") or line.endswith(_WORK_SIGNATURE + "{"):
            out.append("  (void)arg; (void)res; (void)iw; (void)w; (void)mem;")
        elif re.match(r"CASADI_SYMBOL_EXPORT void \w+_release\(int mem\) \{", line):
            out.append("  (void)mem;")
    return "\n".join(out) + "\n"


def unguarded(code: str) -> str:
    """Drop CasADi's NULL tests of each argument and result pointer (arg[i]? arg[i][k] : 0, if (res[i]!=0)):
    for the kernels, which only usps_controller.c calls, always with every pointer valid."""
    code = re.sub(r"arg\[(\d+)\]\? arg\[\1\]\[(\d+)\] : 0", r"arg[\1][\2]", code)
    return re.sub(r"if \(res\[(\d+)\]!=0\) (res\[\1\]\[\d+\]=)", r"\2", code)


_SIGN_RE = re.compile(r"^\s*(a\d+)=casadi_sign\((a\d+)\);$")


def signed_power(code: str) -> str:
    """sig^a(v) = sign(v)|v|^a (17) as CasADi prints it,
        s=casadi_sign(v); v=casadi_fabs(v); …; v=usps_pow(v,e); s=(s*v);
    → s=usps_sig_pow(v,e) where the power stood. In double usps_sig_pow is those operations (usps_real.h,
    bit for bit); in single one call keeps the sign in a bit instead of a compare, a branch and a multiply.

    Refuses (AssertionError) any other power: the kernels' only powers are those of sig^a, and the fast
    power is defined for them alone."""
    lines = code.splitlines()
    drop: set[int] = set()
    for i, line in enumerate(lines):
        m = _SIGN_RE.match(line)
        if not m:
            continue
        s, v = m.groups()
        assert lines[i + 1].strip() == f"{v}=casadi_fabs({v});", f"sign without |v|: {line}"
        j = next(k for k in range(i + 2, len(lines)) if "usps_pow(" in lines[k])
        power = re.match(rf"^(\s*){v}=usps_pow\({v},(a\d+)\);$", lines[j])
        assert power and lines[j + 1].strip() in (f"{s}=({s}*{v});", f"{s}=({v}*{s});"), f"not sig^a: {lines[j]}"
        # v keeps its signed value now: nothing in between may read or write it or s, nor read v after
        assert not any(re.search(rf"\b({s}|{v})\b", lines[k]) for k in range(i + 2, j)), f"v or s in use: {line}"
        assert _dead_after(lines, v, j + 2), f"|v|^a read again: {line}"
        lines[j] = f"{power.group(1)}{s}=usps_sig_pow({v},{power.group(2)});"
        drop.update((i, i + 1, j + 1))
    out = [line for k, line in enumerate(lines) if k not in drop]
    assert not any("usps_pow(" in line for line in out), "a power that is not sig^a"
    return _unused_helpers_dropped("\n".join(out) + "\n")


def _unused_helpers_dropped(code: str) -> str:
    """Drop CasADi's static helper functions (casadi_sign, casadi_fabs, …) nothing calls any more
    (-Wunused-function clean)."""
    lines = code.splitlines()
    for name in re.findall(r"^static casadi_real (casadi_\w+)\(", code, re.M):
        if len(re.findall(rf"\b{name}\(", code)) > 1:
            continue
        first = next(k for k, line in enumerate(lines) if line.startswith(f"static casadi_real {name}("))
        last = first if lines[first].endswith("}") else next(k for k in range(first, len(lines)) if lines[k] == "}")
        del lines[first:last + 2 if last + 1 < len(lines) and not lines[last + 1] else last + 1]
    return "\n".join(lines) + "\n"


_OUTPUT_RE = re.compile(r"^(\s*)res\[\d+\]\[\d+\]=(a\d+);$")


def finite_outputs(code: str) -> str:
    """The kernel's return value: 0 iff every output it wrote is finite, from the zero sum z += v * 0 taken as
    each value is stored (NaN and inf make it NaN), while the value is still in a register; the caller then
    reads none of them back to check. The outputs themselves are unchanged."""
    lines = code.splitlines()
    for i, line in enumerate(lines):
        if _FUNCTION_RE.match(line):
            lines[i] += "\n  casadi_real usps_z=USPS_R(0.);"
            end = next(k for k in range(i + 1, len(lines)) if lines[k].startswith("}"))
            assert lines[end - 1] == "  return 0;", lines[end - 1]
            lines[end - 1] = "  return usps_z <= USPS_R(0.) ? 0 : 1;"
            continue
        out = _OUTPUT_RE.match(line)
        if out:
            lines[i] += f"\n{out.group(1)}usps_z=usps_fma({out.group(2)},USPS_R(0.),usps_z);"
        else:
            assert not re.match(r"^\s*res\[", line), f"an output not stored from a variable: {line}"
    return "\n".join(lines) + "\n"


_POINTER_RE = re.compile(r"\b(arg|res)\[(\d+)\]\[")


def hoisted_pointers(code: str) -> str:
    """arg[i][k] and res[i][k] → usps_argi[k], usps_resi[k], the pointers read once at the top of the
    function: for all the compiler knows a math call could change arg[] and res[], so the kernel reloaded
    each pointer after every call; locals stay in registers. The same loads and stores of values."""
    lines = code.splitlines()
    for i, line in enumerate(lines):
        if not _FUNCTION_RE.match(line):
            continue
        end = next(k for k in range(i + 1, len(lines)) if lines[k].startswith("}"))
        used = sorted({(m.group(1), int(m.group(2))) for k in range(i + 1, end)
                       for m in _POINTER_RE.finditer(lines[k])}, key=lambda u: (u[0] != "arg", u[1]))
        for k in range(i + 1, end):
            lines[k] = _POINTER_RE.sub(r"usps_\1\2[", lines[k])
        lines[i] += "".join(f"\n  {'const casadi_real' if kind == 'arg' else 'casadi_real'}* "
                            f"usps_{kind}{n} = {kind}[{n}];"
                            for kind, n in used)
    return "\n".join(lines) + "\n"


_TRIG_RE = re.compile(r"^(\s*)(a\d+)=usps_(sin|cos|tan)\((a\d+)\);$")
_ASSIGN_RE = re.compile(r"^\s*(a\d+)=")
_FUNCTION_RE = re.compile(r"^static int casadi_f\d+\(.*\) \{$")


def _trig_groups(lines: list[str]) -> list[tuple[int, int, list[int]]]:
    """[(first, second, tans)]: line indices of sin(v) and cos(v) (either order) with v unchanged from the
    first to the second, and of the tan(v) after them while v is still unchanged."""
    groups: list[tuple[int, int, list[int]]] = []
    open_: dict[str, tuple[int, str]] = {}
    done: dict[str, tuple[int, int, list[int]]] = {}
    for i, line in enumerate(lines):
        if _FUNCTION_RE.match(line):
            open_, done = {}, {}
        m = _TRIG_RE.match(line)
        if m:
            _, target, fn, v = m.groups()
            if fn == "tan":
                if v in done:
                    done[v][2].append(i)
            elif v in open_ and open_[v][1] != fn:
                groups.append((open_.pop(v)[0], i, []))
                done[v] = groups[-1]
            elif target != v:
                open_[v] = (i, fn)
        a = _ASSIGN_RE.match(line)
        if a:  # v changes: what follows is trigonometry of a new value
            open_.pop(a.group(1), None)
            done.pop(a.group(1), None)
    return sorted(groups)


def _matched(pattern: re.Pattern[str], line: str) -> re.Match[str]:
    m = pattern.match(line)
    assert m, f"{pattern.pattern} no longer matches {line!r}"
    return m


def fused_sincos(code: str) -> str:
    """sin(v) and cos(v) of one CasADi variable → one usps_sincos(v, &s, &c) where the first stood, and
    tan(v) after them → usps_tan_sc(v, s, c).

    In double precision usps_sincos and usps_tan_sc are the separate libm calls (bit for bit the same
    results); in single precision one argument reduction serves both, and tan is s/c (usps_real.h)."""
    lines = code.splitlines()
    names: dict[int, list[str]] = {}
    for k, (first, second, tans) in enumerate(_trig_groups(lines)):
        s, c = f"usps_s{k}", f"usps_c{k}"
        for i in (first, second):
            indent, target, fn, v = _matched(_TRIG_RE, lines[i]).groups()
            fused = f"{indent}{target}={s if fn == 'sin' else c};"
            lines[i] = f"{indent}usps_sincos({v}, &{s}, &{c});\n{fused}" if i == first else fused
        for i in tans:
            indent, target, _, v = _matched(_TRIG_RE, lines[i]).groups()
            lines[i] = f"{indent}{target}=usps_tan_sc({v}, {s}, {c});"
        # declared at the top of the function that holds them
        top = max(j for j in range(first) if _FUNCTION_RE.match(lines[j]))
        names.setdefault(top, []).extend((s, c))
    for top, declared in names.items():
        lines[top] += "\n  casadi_real " + ", ".join(declared) + ";"
    return "\n".join(lines) + "\n"


_MUL_RE = re.compile(r"^(\s*)(a\d+)=(?:\((a\d+)\*(a\d+)\)|casadi_sq\((a\d+)\));$")
_ADD_RE = re.compile(r"^(\s*)(a\d+)=\((a\d+)([+-])(a\d+)\);$")


def _reads(line: str, v: str) -> bool:
    """Whether a statement reads v (an assignment's own target is not a read)."""
    rhs = line.split("=", 1)[1] if _ASSIGN_RE.match(line) else line
    return v in re.findall(r"\ba\d+\b", rhs)


def _next_mention(lines: list[str], v: str, start: int) -> int | None:
    """The first line from start on, within the function, that mentions v (None if none does)."""
    for k in range(start, len(lines)):
        if _FUNCTION_RE.match(lines[k]) or lines[k].startswith("}"):
            return None
        if re.search(rf"\b{v}\b", lines[k]):
            return k
    return None


def _dead_after(lines: list[str], v: str, start: int) -> bool:
    """Whether v's value is never read from start on: next mentioned (if at all) by an overwrite."""
    k = _next_mention(lines, v, start)
    return k is None or ((_ASSIGN_RE.match(lines[k]) or [None, None])[1] == v and not _reads(lines[k], v))


def fused_multiply_add(code: str) -> str:
    """t=(x*y); … u=(t±v) → u=usps_fma(±x, y, ∓v) where that add is t's only use (and x, y are unchanged
    in between): one rounding fewer in single precision (a Cortex-M4F vfma), and in double the same
    multiply then add, bit for bit (usps_real.h). What -ffp-contract=fast would do, without the flag.

    t may be x or y (CasADi reuses its variables): with the multiply gone t keeps x's old value, which is
    what the fma reads, and nothing reads t between the two lines or after the add."""
    lines = code.splitlines()
    assigned = [(_ASSIGN_RE.match(line) or [None, None])[1] for line in lines]

    dead = set()
    for i, line in enumerate(lines):
        m = _MUL_RE.match(line)
        if not m:
            continue
        indent, t, x, y, sq = m.groups()
        x, y = (sq, sq) if sq else (x, y)
        j = _next_mention(lines, t, i + 1)
        add = _ADD_RE.match(lines[j]) if j is not None else None
        if j is None or not add or [add.group(3), add.group(5)].count(t) != 1:
            continue
        if any(assigned[k] in (x, y) for k in range(i + 1, j)):
            continue
        if assigned[j] != t and not _dead_after(lines, t, j + 1):
            continue
        _, u, p, op, q = add.groups()
        if p == t:  # t + q, t - q
            lines[j] = f"{indent}{u}=usps_fma({x},{y},{q if op == '+' else '-' + q});"
        else:  # p + t, p - t
            lines[j] = f"{indent}{u}=usps_fma({x if op == '+' else '-' + x},{y},{p});"
        lines[i] = ""  # mentions nothing now
        dead.add(i)
    return _declared_only_used("\n".join(line for i, line in enumerate(lines) if i not in dead) + "\n")


def _declared_only_used(code: str) -> str:
    """Drop work variables no statement mentions any more from CasADi's declarations (-Wunused clean)."""
    used = collections.Counter(re.findall(r"\ba\d+\b", code))
    out = []
    for line in code.splitlines():
        m = re.match(r"^(\s*)casadi_real ((?:a\d+, )*a\d+);$", line)
        if m:
            names = [v for v in m.group(2).split(", ") if used[v] > 1]
            if not names:
                continue
            line = f"{m.group(1)}casadi_real {', '.join(names)};"
        out.append(line)
    return "\n".join(out) + "\n"


# --- the passes over CasADi's printed C, in the order they run ------------------------------------------

@dataclass(frozen=True)
class Pass:
    """One rewrite of CasADi's printed C: a function of the text, what it rewrites and what it refuses."""

    name: str
    rewrite: Callable[[str], str]
    rewrites: str
    refuses: str
    kernels_only: bool  # the controller kernels alone (only usps_controller.c calls them, every pointer valid)


PASSES = (
    Pass("portable_c", portable_c, "literals to USPS_R(x), libm calls to usps_*, unused arguments cast to void, "
         "CasADi's helpers static", "nothing: text it does not recognise is left as printed", False),
    Pass("fused_sincos", fused_sincos, "sin(v) and cos(v) of one unchanged variable to one usps_sincos, and tan(v) "
         "after them to usps_tan_sc", "pairs across a new value of v", False),
    Pass("fused_multiply_add", fused_multiply_add, "a product whose only use is one add to usps_fma",
         "products read again, or whose factors change before the add", False),
    Pass("unguarded", unguarded, "CasADi's NULL tests of argument and result pointers dropped",
         "nothing: pointers are the caller's contract", True),
    Pass("signed_power", signed_power, "sign(v)|v|^a (sig^a of (17)) to one usps_sig_pow",
         "any other power (AssertionError): the fast power is defined for sig^a alone", True),
    Pass("finite_outputs", finite_outputs, "each stored output enters a zero sum; the kernel returns 0 iff all "
         "are finite", "an output not stored from a variable (AssertionError)", True),
    Pass("hoisted_pointers", hoisted_pointers, "arg[i]/res[i] read once at the top of the function",
         "nothing", True),
)


def apply_passes(code: str, kernel: bool) -> str:
    """CasADi's printed C through every pass of PASSES in order (the kernel-only ones when kernel)."""
    for p in PASSES:
        if kernel or not p.kernels_only:
            code = p.rewrite(code)
    return code


def documented(*builders: Callable[[], Any]) -> list[tuple[Function, str]]:
    """[(function, doc)] of zero-argument builders: each generated function's documentation is the docstring of
    the Python function that builds it (one source for both)."""
    import inspect

    out = []
    for build in builders:
        made = build()
        for f in made if isinstance(made, (list, tuple)) else [made]:
            out.append((f, inspect.getdoc(build) or ""))
    return out


def function_doc(f: Function, doc: str) -> str:
    """A generated dynamics function's header docstring: what it computes, then its inputs and outputs with their
    sizes (column-major, as CasADi stores them)."""
    from usps import spec

    layouts = {("x", 16): spec.PAYLOAD_STATE, ("x", 12): spec.UAV_STATE, ("xi1", 5): spec.XI1, ("xi2", 5): spec.XI2,
               ("p", 4): spec.PARAMS, ("Theta", 3): spec.THETA, ("J", 3): ("Jxx", "Jyy", "Jzz")}
    layouts.update({("xdot", n): tuple(f"d{name}/dt" for name in names) for (key, n), names in layouts.items()
                    if key == "x"})

    def line(name: str, r: int, c: int) -> str:
        entries = layouts.get((name, r)) if c == 1 else None
        size = f"{name}[{r}]" if c == 1 else f"{name}[{r}x{c}]"
        return f"  {size:<12} {', '.join(entries)}" if entries else f"  {size}"

    io = ["", "Inputs:", *(line(f.name_in(i), f.size1_in(i), f.size2_in(i)) for i in range(f.n_in())),
          "Outputs (matrices column-major):",
          *(line(f.name_out(i), f.size1_out(i), f.size2_out(i)) for i in range(f.n_out()))]
    first, *rest = doc.splitlines() or [""]
    # a builder of several functions names each in its docstring: prefixing one name would mislabel the others
    lines = [first if first.startswith("usps_") else f"{f.name()}: {first}", *rest] + io
    return "/*\n" + "".join(f" * {line}".rstrip() + "\n" for line in lines) + " */\n"


def casadi_c(functions: list[Function], basename: str, prefix: str) -> tuple[str, str]:
    """(C, header) exactly as CasADi prints them, before any pass."""
    import os
    import tempfile

    cg = ca.CodeGenerator(basename + ".c", {
        "with_header": True, "casadi_real": "usps_real", "casadi_int": "int", "prefix": prefix,
        "verbose": False, "with_export": True,
    })
    for f in functions:
        cg.add(f)
    with tempfile.TemporaryDirectory() as tmp:
        cwd = os.getcwd()
        os.chdir(tmp)
        try:
            cg.generate()
            with open(basename + ".c") as c, open(basename + ".h") as h:
                return c.read(), h.read()
        finally:
            os.chdir(cwd)


def generate(functions: list[Function], basename: str, prefix: str, source: str, doc: str = "",
             kernel: bool = False) -> dict[str, str]:
    """Emit ``basename``.c/.h for CasADi functions, through PASSES; returns {filename: text}.

    doc: the header's docstring (what the functions compute, their inputs and outputs); the header
    always states each function's operation count.
    """
    c_text, h_text = casadi_c(functions, basename, prefix)
    banner = provenance.c_banner(source)
    guard = basename.upper() + "_H"
    ops = "".join(f" * {f.name()}: {describe_ops(op_counts(f))}\n" for f in functions)
    h = (banner + f"#ifndef {guard}\n#define {guard}\n\n#include \"usps_real.h\"\n\n" + doc
         + "/* Operation counts per call:\n" + ops + " */\n\n" + portable_c(h_text)
         + f"\n#endif /* {guard} */\n")
    c = banner + f"#include \"{basename}.h\"\n" + apply_passes(c_text, kernel)
    return {basename + ".c": c, basename + ".h": h}
