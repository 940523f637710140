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
        if e.func is sp.atan2:
            return ca.atan2(self(e.args[0]), self(e.args[1]))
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
        s=casadi_sign(v); w=casadi_fabs(v); …; P=usps_pow(w,e); R=(s*P);
    (w, P, R may reuse v and s, as CasADi does where it reuses variables) → R=usps_sig_pow(v,e) where the power
    stood. In double usps_sig_pow is those operations (usps_real.h, bit for bit); in single one call keeps the
    sign in a bit instead of a compare, a branch and a multiply.

    Refuses (AssertionError) any other power: the kernels' only powers are those of sig^a, and the fast
    power is defined for them alone."""
    lines = code.splitlines()
    drop: set[int] = set()
    for i, line in enumerate(lines):
        m = _SIGN_RE.match(line)
        if not m:
            continue
        s, v = m.groups()
        absolute = re.match(rf"^\s*(a\d+)=casadi_fabs\({v}\);$", lines[i + 1])
        assert absolute, f"sign without |v|: {line}"
        w = absolute.group(1)
        j = next(k for k in range(i + 2, len(lines)) if "usps_pow(" in lines[k])
        power = re.match(rf"^(\s*)(a\d+)=usps_pow\({w},(a\d+)\);$", lines[j])
        assert power, f"not sig^a: {lines[j]}"
        indent, P, e = power.groups()
        product = re.match(rf"^\s*(a\d+)=\(({s}\*{P}|{P}\*{s})\);$", lines[j + 1])
        assert product, f"not sig^a: {lines[j + 1]}"
        R = product.group(1)
        # v keeps its signed value to the power's line; s, |v| and |v|^a are read by nothing else
        assert not any(re.search(rf"\b({s}|{v}|{w})\b", lines[k]) for k in range(i + 2, j)), f"in use: {line}"
        # the dropped lines no longer assign s, |v| or |v|^a: none may be read after the product
        assert all(_dead_after(lines, u, j + 2) for u in {s, w, P} - {R}), f"sign(v), |v| or |v|^a read again: {line}"
        lines[j] = f"{indent}{R}=usps_sig_pow({v},{e});"
        drop.update((i, i + 1, j + 1))
    out = [line for k, line in enumerate(lines) if k not in drop]
    assert not any("usps_pow(" in line for line in out), "a power that is not sig^a"
    return _declared_only_used(_unused_helpers_dropped("\n".join(out) + "\n"))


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
    each value is stored (NaN and inf make it NaN), while the value is still in a register, tested by its bits
    (usps_isfinite: no compiler assumption about NaN folds it); the caller then
    reads none of them back to check. The outputs themselves are unchanged."""
    lines = code.splitlines()
    for i, line in enumerate(lines):
        if _FUNCTION_RE.match(line):
            lines[i] += "\n  casadi_real usps_z=USPS_R(0.);"
            end = next(k for k in range(i + 1, len(lines)) if lines[k].startswith("}"))
            assert lines[end - 1] == "  return 0;", lines[end - 1]
            lines[end - 1] = "  return usps_isfinite(usps_z) ? 0 : 1;"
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
_NAME_RE = re.compile(r"\b(?:a\d+|usps_[sc]\d+)\b")  # a work variable or a fused sine/cosine
_FUNCTION_RE = re.compile(r"^static int casadi_f\d+\(.*\) \{$")


def _trig_groups(lines: list[str]) -> list[tuple[int, int, list[int]]]:
    """[(first, second, tans)]: line indices of sin(v) and cos(v) (either order) with v unchanged from the
    first to the second, and of every tan(v) while v is unchanged, before them or after: a kernel that computes
    tan(v) before sin(v) must still get s/c, or it differs in single precision from one that computes it after
    (the attitude loop alone against the whole step)."""
    groups: list[tuple[int, int, list[int]]] = []
    open_: dict[str, tuple[int, str]] = {}
    done: dict[str, tuple[int, int, list[int]]] = {}
    early: dict[str, list[int]] = {}  # tan(v) seen before any sin(v), cos(v) of this value of v
    for i, line in enumerate(lines):
        if _FUNCTION_RE.match(line):
            open_, done, early = {}, {}, {}
        m = _TRIG_RE.match(line)
        if m:
            _, target, fn, v = m.groups()
            if fn == "tan":
                if v in done:
                    done[v][2].append(i)
                elif target != v:
                    early.setdefault(v, []).append(i)
            elif v in open_ and open_[v][1] != fn:
                groups.append((open_.pop(v)[0], i, early.pop(v, [])))
                done[v] = groups[-1]
            elif target != v:
                open_[v] = (i, fn)
        a = _ASSIGN_RE.match(line)
        if a:  # v changes: what follows is trigonometry of a new value
            open_.pop(a.group(1), None)
            done.pop(a.group(1), None)
            early.pop(a.group(1), None)
    return sorted(groups)


def _matched(pattern: re.Pattern[str], line: str) -> re.Match[str]:
    m = pattern.match(line)
    assert m, f"{pattern.pattern} no longer matches {line!r}"
    return m


def fused_sincos(code: str) -> str:
    """sin(v) and cos(v) of one CasADi variable → one usps_sincos(v, &s, &c) where the first of them or of the
    tan(v) of that value stood, and each tan(v) → usps_tan_sc(v, s, c).

    In double precision usps_sincos and usps_tan_sc are the separate libm calls (bit for bit the same
    results); in single precision one argument reduction serves both, and tan is s/c (usps_real.h)."""
    lines = code.splitlines()
    names: dict[int, list[str]] = {}
    for k, (first, second, tans) in enumerate(_trig_groups(lines)):
        s, c = f"usps_s{k}", f"usps_c{k}"
        at = min([first, *tans])
        for i in (first, second, *tans):
            indent, target, fn, v = _matched(_TRIG_RE, lines[i]).groups()
            value = {"sin": s, "cos": c, "tan": f"usps_tan_sc({v}, {s}, {c})"}[fn]
            fused = f"{indent}{target}={value};"
            lines[i] = f"{indent}usps_sincos({v}, &{s}, &{c});\n{fused}" if i == at else fused
        # declared at the top of the function that holds them
        top = max(j for j in range(at) if _FUNCTION_RE.match(lines[j]))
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
    used = collections.Counter(_NAME_RE.findall(code))
    out = []
    for line in code.splitlines():
        m = re.match(r"^(\s*)casadi_real ((?:(?:a\d+|usps_[sc]\d+), )*(?:a\d+|usps_[sc]\d+));$", line)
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
         "before or after them to usps_tan_sc", "pairs across a new value of v", False),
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
    code = _text_passes(code)
    return _kernel_passes(code) if kernel else code


def _text_passes(code: str) -> str:
    for p in PASSES:
        if not p.kernels_only:
            code = p.rewrite(code)
    return code


def _kernel_passes(code: str) -> str:
    for p in PASSES:
        if p.kernels_only:
            code = p.rewrite(code)
    return code


# --- the one-call step: the two loops' statements, each value computed once ------------------------------

_GUARDED_ARG_RE = re.compile(r"arg\[(\d+)\]\? arg\[\1\]\[(\d+)\] : 0")
_STORE_RE = re.compile(r"^\s*if \(res\[(\d+)\]!=0\) res\[\1\]\[(\d+)\]=(a\d+);$")
_SINCOS_RE = re.compile(r"^\s*usps_sincos\((a\d+), &(usps_s\d+), &(usps_c\d+)\);$")


def _body(code: str) -> tuple[int, int, list[str]]:
    """(first, last, lines): the statements of the one CasADi function in code, lines[first:last]."""
    lines = code.splitlines()
    head = [k for k, line in enumerate(lines) if _FUNCTION_RE.match(line)]
    assert len(head) == 1, "one function per kernel file"
    end = next(k for k in range(head[0], len(lines)) if lines[k] == "}")
    assert lines[end - 1] == "  return 0;", lines[end - 1]
    return head[0] + 1, end - 1, lines


def composed_step(step_c: str, command_c: str, attitude_c: str, command_args: dict[int, int],
                  attitude_args: dict[tuple[int, int], str], attitude_res: dict[int, int]) -> str:
    """The one-call step's C: the position loop's statements, then the attitude loop's reading the commands the
    position loop stored, with every statement whose value an earlier one already computed dropped (the
    trigonometry of Θ, Θ̇ = Π ω). Each output is then the very arithmetic of the split loops, so the same bits
    in every precision and under any fma contraction: CasADi's symbolic composition would instead simplify
    across the boundary (a - (-b) → a + b, which reorders sums), and fuse or round differently.

    All three texts have been through the text passes (step_c for its wrapper alone); command_args renumbers the
    position loop's arguments for the step's, attitude_args gives each attitude argument (index, entry) the
    step's C expression: "arg[0][10]" or "res" for the command the position loop stores there (the same
    index), attitude_res renumbers its results."""
    c_first, c_last, c_lines = _body(command_c)
    a_first, a_last, a_lines = _body(attitude_c)
    command = c_lines[c_first:c_last]
    offset = 1 + max(int(v[1:]) for v in re.findall(r"\ba\d+\b", "\n".join(command)))
    trig = 1 + max([int(v) for v in re.findall(r"\busps_[sc](\d+)\b", "\n".join(command))] + [-1])
    stored = {(int(m.group(1)), int(m.group(2))): m.group(3) for m in map(_STORE_RE.match, command) if m}

    def position(m: re.Match[str]) -> str:
        n = command_args[int(m.group(1))]
        return f"arg[{n}]? arg[{n}][{m.group(2)}] : 0"

    def attitude_arg(m: re.Match[str]) -> str:
        i, k = int(m.group(1)), int(m.group(2))
        where = attitude_args[(i, k)]
        if where == "res":
            return stored[(i, k)]
        n, entry = re.fullmatch(r"arg\[(\d+)\]\[(\d+)\]", where).groups()  # type: ignore[union-attr]
        return f"arg[{n}]? arg[{n}][{entry}] : 0"

    def renamed(line: str) -> str:
        line = re.sub(r"\ba(\d+)\b", lambda m: f"a{int(m.group(1)) + offset:03d}", line)
        line = re.sub(r"\busps_([sc])(\d+)\b", lambda m: f"usps_{m.group(1)}{int(m.group(2)) + trig}", line)
        line = re.sub(r"^(\s*if \(res\[)(\d+)(\]!=0\) res\[)\d+\]",
                      lambda m: f"{m.group(1)}{attitude_res[int(m.group(2))]}{m.group(3)}"
                                f"{attitude_res[int(m.group(2))]}]", line)
        return _GUARDED_ARG_RE.sub(attitude_arg, line)

    merged = [_GUARDED_ARG_RE.sub(position, line) for line in command]
    merged += [renamed(line) for line in a_lines[a_first:a_last]]

    declarations, statements = [], []
    alias: dict[str, str] = {}
    seen: dict[str, str] = {}
    assigned: set[str] = set()
    for line in merged:
        stripped = line.strip()
        if stripped.startswith("casadi_real "):
            declarations.append(line)
            continue
        if stripped.startswith("(void)"):
            continue
        line = _NAME_RE.sub(lambda m: alias.get(m.group(0), m.group(0)), line)
        sc = _SINCOS_RE.match(line)
        if sc:
            v, s, c = sc.groups()
            if f"sincos {v}" in seen:
                alias[s], alias[c] = seen[f"sincos {v}"].split()
                continue
            seen[f"sincos {v}"] = f"{s} {c}"
            statements.append(line)
            continue
        a = re.match(r"^\s*(a\d+)=(.*);$", line)
        if a:
            target, rhs = a.groups()
            assert target not in assigned, f"a kernel printed with variable reuse: {line}"
            assigned.add(target)
            if re.fullmatch(r"a\d+|usps_[sc]\d+", rhs):  # a copy: an attitude argument that is a command
                alias[target] = rhs
                continue
            if rhs in seen:
                alias[target] = seen[rhs]
                continue
            seen[rhs] = target
        statements.append(line)
    lines = step_c.splitlines()
    s_first, s_last, _ = _body(step_c)
    body = ["  (void)arg; (void)res; (void)iw; (void)w; (void)mem;", *declarations, *statements]
    return _declared_only_used("\n".join(lines[:s_first] + body + lines[s_last:]) + "\n")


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
             kernel: bool = False, composed_of: tuple[Function, Function, dict[str, Any]] | None = None
             ) -> dict[str, str]:
    """Emit ``basename``.c/.h for CasADi functions, through PASSES; returns {filename: text}.

    doc: the header's docstring (what the functions compute, their inputs and outputs); the header
    always states each function's operation count. composed_of: (command, attitude, how their arguments map)
    for the one-call step, whose body is then theirs (composed_step).
    """
    c_text, h_text = casadi_c(functions, basename, prefix)
    banner = provenance.c_banner(source)
    guard = basename.upper() + "_H"
    ops = "".join(f" * {f.name()}: {describe_ops(op_counts(f))}\n" for f in functions)
    h = (banner + f"#ifndef {guard}\n#define {guard}\n\n#include \"usps_real.h\"\n\n" + doc
         + "/* Operation counts per call:\n" + ops + " */\n\n" + portable_c(h_text)
         + f"\n#endif /* {guard} */\n")
    if composed_of:
        command, attitude, maps = composed_of
        position_c, attitude_c = (_text_passes(casadi_c([f], f.name(), f.name())[0]) for f in (command, attitude))
        body = composed_step(_text_passes(c_text), position_c, attitude_c, **maps)
        c = banner + f"#include \"{basename}.h\"\n" + (_kernel_passes(body) if kernel else body)
    else:
        c = banner + f"#include \"{basename}.h\"\n" + apply_passes(c_text, kernel)
    return {basename + ".c": c, basename + ".h": h}
