"""Numbers, polynomials and transfer functions as the stability grid's README writes them."""

from __future__ import annotations

#: Short names of the Q of ``identification.json`` in the text.
Q_NAMES = {"paper_eq20": "eq 20", "ours_capped": "our capped Q",
           "ours_uncapped": "our uncapped Q", "ours_paper_settings": "our Q at d = 1"}
#: The regression's variants as the text names them.
VARIANT_LABELS = {"capped": "capped (the defaults)", "uncapped": "uncapped (eq 14 as printed)"}
#: The outcomes in a grid table's cell.
SHORT = {"converging": "conv", "growing": "grow", "diverged": "div"}
_SUPERSCRIPT = str.maketrans("0123456789", "⁰¹²³⁴⁵⁶⁷⁸⁹")


def fmt_num(v: float) -> str:
    """4 significant digits, never in exponent notation."""
    return f"{v:.0f}" if abs(v) >= 1e4 else f"{v:.4g}"


def fmt_poly(c) -> str:
    """A polynomial in s from its coefficients, highest power first (``s³ + 318 s² ...``)."""
    n, terms = len(c) - 1, []
    for k, v in enumerate(c):
        p = n - k
        if v == 0 and n > 0:
            continue
        var = "" if p == 0 else ("s" if p == 1 else "s" + str(p).translate(_SUPERSCRIPT))
        mag = fmt_num(abs(v))
        body = var if (mag == "1" and var) else f"{mag}{' ' if var else ''}{var}"
        terms.append(("- " if v < 0 else "+ ") + body)
    text = " ".join(terms)
    return text[2:] if text.startswith("+ ") else "-" + text[2:]


def fmt_tf(tf) -> str:
    """``num / (den)``, the numerator in parentheses when it has several terms."""
    num = fmt_poly(tf.num)
    return f"{num if len(tf.num) == 1 else f'({num})'} / ({fmt_poly(tf.den)})"


def fmt_gains(a: float, b: float) -> str:
    """``(alpha_t, beta_t)``."""
    return f"({a:g}, {b:g})"


def fmt_cell(gamma: float) -> str:
    """gamma in a grid table's cell: 2 decimals, none from 100 on."""
    return f"{gamma:.2f}" if gamma < 100 else f"{gamma:.0f}"


def fmt_range(lo: float, hi: float, fmt: str = ".3g") -> str:
    """``lo–hi``, or one number when both print alike."""
    a, b = format(lo, fmt), format(hi, fmt)
    return a if a == b else f"{a}–{b}"


def fmt_count(k: int, n: int) -> str:
    """k of n in words: ``none``, ``all`` or the number."""
    return "none" if k == 0 else ("all" if k == n else f"{k}")
