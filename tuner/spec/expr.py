"""Safe expressions in s and named parameters, parsed into rational functions with dead time.

Grammar (a whitelist over Python's ``ast``; the text is never passed to ``eval``): numbers, the
Laplace variable ``s``, parameter names, ``+ - * /``, ``^`` or ``**`` with integer exponents,
parentheses, and ``exp(-tau*s)`` for a dead time. Evaluating an expression at a batch of parameter
values gives numerator and denominator coefficient batches (descending powers of s) and a delay.
"""

from __future__ import annotations

import ast
import keyword
import math
import warnings
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from tuner import settings
from tuner.errors import SpecError, nearest
from tuner.lti import poly
from tuner.lti.tf import TF, Rational

#: Names an expression may use besides the parameters.
RESERVED_NAMES = frozenset({"s", "exp"})

_BINARY_OPS = (ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow)


_S = Rational(np.array([[1.0, 0.0]]), np.ones((1, 1)), np.zeros(1))


@dataclass(frozen=True)
class Expression:
    """A parsed, validated expression.

    Attributes
    ----------
    text
        The source text, as written.
    parameters
        Parameter names the expression uses.
    has_s
        Whether the Laplace variable appears (outside a dead time).
    has_delay
        Whether the expression contains ``exp(...)``.
    """

    text: str
    parameters: frozenset[str]
    has_s: bool
    has_delay: bool
    _tree: ast.expr = field(repr=False, compare=False)
    _delay_keys: tuple[str, ...] = field(repr=False, compare=False, default=())

    def evaluate(self, values: Mapping[str, ArrayLike] | None = None) -> Rational:
        """Coefficients at a batch of parameter values.

        Parameters
        ----------
        values
            Parameter name -> scalar or array of shape ``(N,)``. Names the expression does not use
            are ignored.

        Returns
        -------
        Rational
            Trimmed numerator/denominator batches and the delay per row.
        """
        values = values or {}
        missing = self.parameters - set(values)
        if missing:
            raise SpecError(
                f"no value for parameter(s) {sorted(missing)} of expression {self.text!r}"
            )
        arrays = {name: np.atleast_1d(np.asarray(values[name], float)) for name in self.parameters}
        with np.errstate(all="ignore"):
            try:
                result = _Evaluator(arrays).visit(self._tree).trimmed()
            except RecursionError:
                raise SpecError("expression too deeply nested to evaluate") from None
        if not (np.all(np.isfinite(result.num)) and np.all(np.isfinite(result.den))):
            raise SpecError(f"expression {self.text!r} has non-finite coefficients at these values")
        return result

    @property
    def tree(self) -> ast.expr:
        """The checked syntax tree (the whitelist of :func:`parse`), for other evaluators of the
        same expression (say over intervals)."""
        return self._tree

    def tf(self) -> TF:
        """The coefficients of a parameter-free expression without dead time, as a :class:`TF`.

        Raises
        ------
        SpecError
            If the expression has parameters or a dead time.
        """
        if self.parameters:
            raise SpecError(
                f"expression uses parameters {sorted(self.parameters)}",
                expected="a fixed transfer function",
                got=self.text,
            )
        if self.has_delay:
            raise SpecError("a dead time is not allowed here", got=self.text)
        value = self.evaluate()
        return TF(tuple(value.num[0].tolist()), tuple(value.den[0].tolist()))


def parse(
    text: object,
    parameters: Iterable[str] = (),
    *,
    source: str | None = None,
    key: str | None = None,
) -> Expression:
    """Parse ``text`` into an :class:`Expression` over ``s`` and the given parameter names.

    Parameters
    ----------
    text
        Expression text; an int or float is accepted as a constant.
    parameters
        Names the expression may use besides ``s``.
    source, key
        Where the text came from (file and dotted key), for error messages.

    Raises
    ------
    SpecError
        On anything outside the grammar, with source, key and the reason.

    Examples
    --------
    >>> e = parse("K/(s*(T*s + 1))", ["K", "T"])
    >>> r = e.evaluate({"K": 2.0, "T": 0.5})
    >>> r.num.tolist(), r.den.tolist()
    ([[2.0]], [[0.5, 1.0, 0.0]])
    """
    allowed = frozenset(parameters)

    def fail(reason: str) -> SpecError:
        return SpecError(reason, source=source, key=key, expected="an expression in s", got=text)

    if isinstance(text, bool) or not isinstance(text, (str, int, float)):
        raise fail("not a string or number")
    if not isinstance(text, str):
        try:
            finite = math.isfinite(text)
        except OverflowError:  # an int too large for a float
            finite = False
        if not finite:
            raise fail("non-finite number")
        text = repr(text)
    if len(text) > settings.EXPR_MAX_LENGTH:
        raise fail(f"longer than {settings.EXPR_MAX_LENGTH} characters")
    if not text.strip():
        raise fail("empty expression")
    try:
        # '^' is Python's xor, which binds looser than '+': rewrite it to '**' before parsing.
        with warnings.catch_warnings():
            # Odd text (say an invalid escape) makes ast warn; the user gets our error instead.
            warnings.simplefilter("ignore")
            tree = ast.parse(text.replace("^", "**").strip(), mode="eval").body
    except SyntaxError as exc:
        raise fail(f"syntax error ({exc.msg})") from None
    except (RecursionError, MemoryError, ValueError):
        raise fail("expression too deeply nested or malformed") from None
    checker = _Checker(allowed, fail)
    try:
        checker.visit(tree)
    except RecursionError:
        raise fail("expression too deeply nested") from None
    expression = Expression(
        text=text,
        parameters=frozenset(checker.names),
        has_s=checker.has_s,
        has_delay=checker.has_delay,
        _tree=tree,
        _delay_keys=tuple(checker.delay_keys),
    )
    _check_generic(expression, fail)
    return expression


def check_parameter_name(name: str) -> bool:
    """Whether ``name`` can name a parameter: an identifier, not a keyword, not reserved."""
    return name.isidentifier() and not keyword.iskeyword(name) and name not in RESERVED_NAMES


class _Checker(ast.NodeVisitor):
    """Walks the tree once, rejecting every node outside the grammar."""

    def __init__(self, allowed: frozenset[str], fail) -> None:
        self.allowed = allowed
        self.fail = fail
        self.names: set[str] = set()
        self.has_s = False
        self.has_delay = False
        self.delay_keys: list[str] = []
        self._in_delay = 0

    def generic_visit(self, node: ast.AST) -> None:
        raise self.fail(f"{type(node).__name__.lower()} is not allowed")

    def visit_Constant(self, node: ast.Constant) -> None:
        value = node.value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(f"constant {value!r} is not a real number")
        try:
            finite = math.isfinite(float(value))
        except OverflowError:
            finite = False
        if not finite:
            raise self.fail("non-finite number")

    def visit_Name(self, node: ast.Name) -> None:
        if node.id == "s":
            if not self._in_delay:
                self.has_s = True
        elif node.id in self.allowed:
            self.names.add(node.id)
        elif node.id == "exp":
            raise self.fail("exp is a function: write exp(-tau*s)")
        else:
            raise self.fail(f"unknown name {node.id!r}{_nearest(node.id, self.allowed)}")

    def visit_UnaryOp(self, node: ast.UnaryOp) -> None:
        if not isinstance(node.op, (ast.UAdd, ast.USub)):
            raise self.fail(f"operator {type(node.op).__name__} is not allowed")
        self.visit(node.operand)

    def visit_BinOp(self, node: ast.BinOp) -> None:
        if not isinstance(node.op, _BINARY_OPS):
            raise self.fail(f"operator {type(node.op).__name__} is not allowed")
        if isinstance(node.op, ast.Pow):
            integer_exponent(node.right, self.fail)
            self.visit(node.left)
            return
        self.visit(node.left)
        self.visit(node.right)

    def visit_Call(self, node: ast.Call) -> None:
        if not (isinstance(node.func, ast.Name) and node.func.id == "exp"):
            raise self.fail("the only function allowed is exp(-tau*s)")
        if len(node.args) != 1 or node.keywords:
            raise self.fail("exp takes exactly one argument")
        if self._in_delay:
            raise self.fail("exp inside exp is not allowed")
        self.has_delay = True
        self.delay_keys.append(ast.dump(node.args[0]))
        self._in_delay += 1
        self.visit(node.args[0])
        self._in_delay -= 1


def _nearest(name: str, allowed: frozenset[str]) -> str:
    """The hint after an unknown name: the nearest parameter, and the names known."""
    if not allowed:
        return " (known: s; no parameters are declared)"
    near = nearest(name, allowed)
    hint = f"; did you mean {near!r}?" if near else ""
    return f"{hint} (known: {', '.join(sorted(allowed | {'s'}))})"


def integer_exponent(node: ast.expr, fail) -> int:
    """The integer literal ``node`` of a checked power (a unary sign allowed); ``fail(reason)``
    builds the error raised for anything else."""
    sign = 1
    while isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.UAdd, ast.USub)):
        sign = -sign if isinstance(node.op, ast.USub) else sign
        node = node.operand
    if not (isinstance(node, ast.Constant) and type(node.value) is int):
        raise fail("exponents must be integer literals")
    if node.value > settings.EXPR_MAX_EXPONENT:
        raise fail(f"exponent larger than {settings.EXPR_MAX_EXPONENT}")
    return sign * node.value


class _Evaluator(ast.NodeVisitor):
    """Evaluates a checked tree to a :class:`Rational` batch."""

    def __init__(self, values: Mapping[str, np.ndarray]) -> None:
        self.values = values

    def visit_Constant(self, node: ast.Constant) -> Rational:
        return Rational.constant(float(node.value))

    def visit_Name(self, node: ast.Name) -> Rational:
        if node.id == "s":
            return _S
        return Rational.constant(self.values[node.id])

    def visit_UnaryOp(self, node: ast.UnaryOp) -> Rational:
        operand = self.visit(node.operand)
        return -operand if isinstance(node.op, ast.USub) else operand

    def visit_BinOp(self, node: ast.BinOp) -> Rational:
        if isinstance(node.op, ast.Pow):
            exponent = integer_exponent(node.right, _raise_spec)
            base = self._check_degree(self.visit(node.left), abs(exponent))
            return base**exponent
        left, right = self.visit(node.left), self.visit(node.right)
        if isinstance(node.op, ast.Add):
            return self._check_degree(self._sum(left, right))
        if isinstance(node.op, ast.Sub):
            return self._check_degree(self._sum(left, -right))
        if isinstance(node.op, ast.Mult):
            return self._check_degree(left * right)
        return self._check_degree(left / right)

    def visit_Call(self, node: ast.Call) -> Rational:
        arg = self.visit(node.args[0]).trimmed()
        # exp(a) is a dead time only when a = -tau*s with tau free of s: num = [-tau, 0], den = [d].
        # Padding keeps tau = 0 (where trimming leaves num = [0]) a dead time of zero.
        num = poly.pad_to(arg.num, 2)
        linear = arg.den.shape[1] == 1 and num.shape[1] == 2
        if not linear or np.any(num[:, 1] != 0.0) or np.any(arg.delay != 0.0):
            raise SpecError("exp(...) must be a dead time exp(-tau*s) with tau free of s")
        tau = -num[:, 0] / arg.den[:, 0]
        ones = np.ones((1, 1))
        return Rational(ones, ones, tau)

    @staticmethod
    def _sum(left: Rational, right: Rational) -> Rational:
        # A dead time must multiply the whole expression: terms with different delays do not add.
        if left.delay.shape != right.delay.shape or np.any(left.delay != right.delay):
            both = np.broadcast_arrays(left.delay, right.delay)
            if not np.allclose(both[0], both[1], rtol=1e-12, atol=0.0):
                raise SpecError("a dead time exp(-tau*s) must multiply the whole expression")
        return left + right

    @staticmethod
    def _check_degree(value: Rational, factor: int = 1) -> Rational:
        # Checked before raising to a power, so a nested power cannot build a huge polynomial.
        if (max(value.num.shape[1], value.den.shape[1]) - 1) * factor > settings.EXPR_MAX_DEGREE:
            raise SpecError(f"polynomial degree exceeds {settings.EXPR_MAX_DEGREE}")
        return value


def _raise_spec(reason: str) -> SpecError:
    return SpecError(reason)


def _check_generic(expression: Expression, fail) -> None:
    """Evaluate at a generic parameter point to catch structural errors at parse time.

    Division by an identically zero expression, a malformed dead time or an over-large degree shows
    up at any parameter values; the golden-ratio point avoids accidental cancellations.
    """
    generic = {name: 1.0 + 0.618 * (i + 1) for i, name in enumerate(sorted(expression.parameters))}
    try:
        value = expression.evaluate(generic)
    except SpecError as exc:
        raise fail(exc.detail) from None
    if np.all(value.den == 0.0):
        raise fail("division by zero")
    if np.any(value.delay < 0.0):
        raise fail(
            "a dead time must be exp(-tau*s) with tau >= 0 (a prediction exp(+tau*s) is not causal)"
        )
