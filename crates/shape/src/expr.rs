//! Scalar expressions over a model's named parameters.
//!
//! Every number in a shape tree (a radius, an offset, an angle) is a [`Scalar`]:
//! a constant, a parameter, or arithmetic over them, e.g. `width / 2 - inset`.
//! In a model file a scalar is a JSON number or a string in this small grammar:
//!
//! ```text
//! expr   := term (('+' | '-') term)*
//! term   := unary (('*' | '/') unary)*
//! unary  := '-' unary | atom
//! atom   := number | name | name '(' expr (',' expr)* ')' | '(' expr ')'
//! ```
//! with the functions `sin`, `cos`, `sqrt`, `abs`, `exp`, `ln`, `min`, `max` and the
//! constant `pi`. An expression is at most [`EXPRESSION_CHARS`] characters and
//! [`EXPRESSION_DEPTH`] levels deep (parentheses, calls, and each operator of a chain
//! such as `a + b + c`, which evaluates as `(a + b) + c`): evaluation recurses through
//! the tree, and a 10,000-term sum would overflow the stack.

use crate::ShapeError;
use crate::real::Real;
use idrag_limits::{EXPRESSION_CHARS, EXPRESSION_DEPTH};
use std::fmt;
use std::ops::{Add, Div, Mul, Neg, Sub};

/// A real-valued expression over the model parameters.
#[derive(Clone, Debug, PartialEq)]
pub enum Scalar {
    Const(f64),
    /// A parameter by name, as written by a builder or a model file.
    Named(String),
    /// A parameter by index into the model's parameter vector (after [`Scalar::resolve`]).
    Param(usize),
    Unary(UnaryOp, Box<Scalar>),
    Binary(BinaryOp, Box<Scalar>, Box<Scalar>),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UnaryOp {
    Neg,
    Sin,
    Cos,
    Sqrt,
    Abs,
    Exp,
    Ln,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BinaryOp {
    Add,
    Sub,
    Mul,
    Div,
    Min,
    Max,
}

/// A parameter by name, for the builder API: `p("radius") * 2.0`.
pub fn p(name: &str) -> Scalar {
    Scalar::Named(name.to_string())
}

impl Scalar {
    /// Replaces parameter names by indices; an unknown name is an error.
    pub fn resolve(&mut self, names: &[String]) -> Result<(), ShapeError> {
        match self {
            Scalar::Named(n) => {
                let i = names
                    .iter()
                    .position(|m| m == n)
                    .ok_or_else(|| ShapeError::UnknownParameter(n.clone()))?;
                *self = Scalar::Param(i);
                Ok(())
            }
            Scalar::Unary(_, a) => a.resolve(names),
            Scalar::Binary(_, a, b) => {
                a.resolve(names)?;
                b.resolve(names)
            }
            Scalar::Const(_) | Scalar::Param(_) => Ok(()),
        }
    }

    /// The constant value, if the expression uses no parameter.
    pub fn as_const(&self) -> Option<f64> {
        match self {
            Scalar::Const(c) => Some(*c),
            _ => None,
        }
    }

    /// Evaluates with the parameter values `theta`; `like` fixes device and shape of constants.
    pub fn eval<R: Real>(&self, theta: &[R], like: &R) -> R {
        match self {
            Scalar::Const(c) => like.lit(*c),
            Scalar::Param(i) => theta[*i].clone(),
            // `Model::new` resolves every name, so a named parameter here is a bug of the caller
            // that built a tree by hand and evaluated it without a model.
            Scalar::Named(n) => panic!("parameter `{n}` evaluated before Scalar::resolve"),
            Scalar::Unary(op, a) => {
                let a = a.eval(theta, like);
                match op {
                    UnaryOp::Neg => -a,
                    UnaryOp::Sin => a.sin(),
                    UnaryOp::Cos => a.cos(),
                    UnaryOp::Sqrt => a.sqrt(),
                    UnaryOp::Abs => a.abs(),
                    UnaryOp::Exp => a.exp(),
                    UnaryOp::Ln => a.ln(),
                }
            }
            Scalar::Binary(op, a, b) => {
                // Constants on one side map to the cheaper scalar ops of tensors.
                if let (BinaryOp::Mul, Some(c)) = (op, b.as_const()) {
                    return a.eval(theta, like).mul_c(c);
                }
                if let (BinaryOp::Add, Some(c)) = (op, b.as_const()) {
                    return a.eval(theta, like).add_c(c);
                }
                let (a, b) = (a.eval(theta, like), b.eval(theta, like));
                match op {
                    BinaryOp::Add => a + b,
                    BinaryOp::Sub => a - b,
                    BinaryOp::Mul => a * b,
                    BinaryOp::Div => a / b,
                    BinaryOp::Min => a.min(b),
                    BinaryOp::Max => a.max(b),
                }
            }
        }
    }

    /// Evaluates in `f64` with plain parameter values.
    pub fn value(&self, theta: &[f64]) -> f64 {
        self.eval(theta, &0.0)
    }

    /// Parses the expression grammar of the module docs.
    pub fn parse(src: &str) -> Result<Scalar, ShapeError> {
        let mut p = Parser {
            src,
            pos: 0,
            depth: 0,
        };
        if let Err(e) = EXPRESSION_CHARS.check("its length", src.chars().count()) {
            return Err(p.error(&e.to_string()));
        }
        let e = p.expr()?;
        p.skip_ws();
        if p.pos < src.len() {
            return Err(p.error("unexpected text after the expression"));
        }
        if let Err(e) = EXPRESSION_DEPTH.check("its depth", e.depth()) {
            p.pos = 0;
            return Err(p.error(&e.to_string()));
        }
        Ok(e)
    }

    /// Levels of the tree: 1 for a number or a parameter.
    pub fn depth(&self) -> usize {
        match self {
            Scalar::Const(_) | Scalar::Named(_) | Scalar::Param(_) => 1,
            Scalar::Unary(_, a) => 1 + a.depth(),
            Scalar::Binary(_, a, b) => 1 + a.depth().max(b.depth()),
        }
    }

    fn unary(op: UnaryOp, a: Scalar) -> Scalar {
        Scalar::Unary(op, Box::new(a))
    }
    fn binary(op: BinaryOp, a: Scalar, b: Scalar) -> Scalar {
        Scalar::Binary(op, Box::new(a), Box::new(b))
    }
    pub fn min(self, o: impl Into<Scalar>) -> Scalar {
        Scalar::binary(BinaryOp::Min, self, o.into())
    }
    pub fn max(self, o: impl Into<Scalar>) -> Scalar {
        Scalar::binary(BinaryOp::Max, self, o.into())
    }
    pub fn sin(self) -> Scalar {
        Scalar::unary(UnaryOp::Sin, self)
    }
    pub fn cos(self) -> Scalar {
        Scalar::unary(UnaryOp::Cos, self)
    }
    pub fn sqrt(self) -> Scalar {
        Scalar::unary(UnaryOp::Sqrt, self)
    }
    pub fn abs(self) -> Scalar {
        Scalar::unary(UnaryOp::Abs, self)
    }
}

impl From<f64> for Scalar {
    fn from(v: f64) -> Self {
        Scalar::Const(v)
    }
}
impl From<&Scalar> for Scalar {
    fn from(v: &Scalar) -> Self {
        v.clone()
    }
}
impl From<&str> for Scalar {
    /// A parameter name (not an expression: use [`Scalar::parse`] for those).
    fn from(v: &str) -> Self {
        p(v)
    }
}

macro_rules! scalar_op {
    ($tr:ident, $f:ident, $op:ident) => {
        impl<T: Into<Scalar>> $tr<T> for Scalar {
            type Output = Scalar;
            fn $f(self, o: T) -> Scalar {
                let o = o.into();
                // Fold constants so that built-in trees stay small.
                if let (Some(a), Some(b)) = (self.as_const(), o.as_const()) {
                    return Scalar::Const(
                        Scalar::binary(BinaryOp::$op, a.into(), b.into()).value(&[]),
                    );
                }
                Scalar::binary(BinaryOp::$op, self, o)
            }
        }
        impl<T: Into<Scalar>> $tr<T> for &Scalar {
            type Output = Scalar;
            fn $f(self, o: T) -> Scalar {
                self.clone().$f(o)
            }
        }
        impl $tr<Scalar> for f64 {
            type Output = Scalar;
            fn $f(self, o: Scalar) -> Scalar {
                Scalar::Const(self).$f(o)
            }
        }
    };
}
scalar_op!(Add, add, Add);
scalar_op!(Sub, sub, Sub);
scalar_op!(Mul, mul, Mul);
scalar_op!(Div, div, Div);

impl Neg for Scalar {
    type Output = Scalar;
    fn neg(self) -> Scalar {
        match self {
            Scalar::Const(c) => Scalar::Const(-c),
            s => Scalar::unary(UnaryOp::Neg, s),
        }
    }
}
impl Neg for &Scalar {
    type Output = Scalar;
    fn neg(self) -> Scalar {
        -self.clone()
    }
}

impl fmt::Display for Scalar {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Scalar::Const(c) => write!(f, "{c}"),
            Scalar::Named(n) => write!(f, "{n}"),
            Scalar::Param(i) => write!(f, "${i}"),
            Scalar::Unary(UnaryOp::Neg, a) => write!(f, "-({a})"),
            Scalar::Unary(op, a) => write!(f, "{}({a})", format!("{op:?}").to_lowercase()),
            Scalar::Binary(op, a, b) => match op {
                BinaryOp::Add => write!(f, "({a} + {b})"),
                BinaryOp::Sub => write!(f, "({a} - {b})"),
                BinaryOp::Mul => write!(f, "({a} * {b})"),
                BinaryOp::Div => write!(f, "({a} / {b})"),
                BinaryOp::Min => write!(f, "min({a}, {b})"),
                BinaryOp::Max => write!(f, "max({a}, {b})"),
            },
        }
    }
}

struct Parser<'a> {
    src: &'a str,
    pos: usize,
    /// Open parentheses, calls and signs: the parser recurses once per level, so it
    /// stops at the limit before the stack does.
    depth: usize,
}

impl Parser<'_> {
    fn error(&self, what: &str) -> ShapeError {
        // A refused 4,000-character expression is named by its start, not echoed whole.
        let expr = match self.src.char_indices().nth(60) {
            Some((i, _)) => format!("{}…", &self.src[..i]),
            None => self.src.to_string(),
        };
        ShapeError::Expression {
            expr,
            column: self.pos + 1,
            message: what.to_string(),
        }
    }
    fn skip_ws(&mut self) {
        while self.peek().is_some_and(|c| c.is_whitespace()) {
            self.pos += 1;
        }
    }
    fn peek(&self) -> Option<char> {
        self.src[self.pos..].chars().next()
    }
    fn eat(&mut self, c: char) -> bool {
        self.skip_ws();
        if self.peek() == Some(c) {
            self.pos += c.len_utf8();
            true
        } else {
            false
        }
    }
    fn expr(&mut self) -> Result<Scalar, ShapeError> {
        let mut a = self.term()?;
        loop {
            if self.eat('+') {
                a = a + self.term()?;
            } else if self.eat('-') {
                a = a - self.term()?;
            } else {
                return Ok(a);
            }
        }
    }
    fn term(&mut self) -> Result<Scalar, ShapeError> {
        let mut a = self.unary()?;
        loop {
            if self.eat('*') {
                a = a * self.unary()?;
            } else if self.eat('/') {
                a = a / self.unary()?;
            } else {
                return Ok(a);
            }
        }
    }
    fn unary(&mut self) -> Result<Scalar, ShapeError> {
        self.depth += 1;
        if self.depth > EXPRESSION_DEPTH.max as usize {
            let e = EXPRESSION_DEPTH
                .error("its nesting", format!("more than {}", EXPRESSION_DEPTH.max));
            return Err(self.error(&e.to_string()));
        }
        let r = if self.eat('-') {
            self.unary().map(|a| -a)
        } else {
            self.atom()
        };
        self.depth -= 1;
        r
    }
    fn atom(&mut self) -> Result<Scalar, ShapeError> {
        self.skip_ws();
        if self.eat('(') {
            let e = self.expr()?;
            if !self.eat(')') {
                return Err(self.error("expected `)`"));
            }
            return Ok(e);
        }
        let start = self.pos;
        match self.peek() {
            Some(c) if c.is_ascii_digit() || c == '.' => {
                while self
                    .peek()
                    .is_some_and(|c| c.is_ascii_digit() || c == '.' || c == 'e' || c == 'E')
                {
                    // An exponent may carry a sign: 1e-3.
                    let was_e = matches!(self.peek(), Some('e' | 'E'));
                    self.pos += 1;
                    if was_e && matches!(self.peek(), Some('+' | '-')) {
                        self.pos += 1;
                    }
                }
                self.src[start..self.pos]
                    .parse::<f64>()
                    .map(Scalar::Const)
                    .map_err(|_| {
                        self.pos = start;
                        self.error("malformed number")
                    })
            }
            Some(c) if c.is_alphabetic() || c == '_' => {
                while self.peek().is_some_and(|c| c.is_alphanumeric() || c == '_') {
                    self.pos += 1;
                }
                let name = &self.src[start..self.pos];
                if self.eat('(') {
                    let mut args = vec![self.expr()?];
                    while self.eat(',') {
                        args.push(self.expr()?);
                    }
                    if !self.eat(')') {
                        return Err(self.error("expected `)` after the arguments"));
                    }
                    let arity = |n: usize, p: &Self| {
                        if args.len() == n {
                            Ok(())
                        } else {
                            Err(p.error(&format!("`{name}` takes {n} argument(s)")))
                        }
                    };
                    let f = match name {
                        "sin" | "cos" | "sqrt" | "abs" | "exp" | "ln" => {
                            arity(1, self)?;
                            let a = args.remove(0);
                            match name {
                                "sin" => a.sin(),
                                "cos" => a.cos(),
                                "sqrt" => a.sqrt(),
                                "exp" => Scalar::unary(UnaryOp::Exp, a),
                                "ln" => Scalar::unary(UnaryOp::Ln, a),
                                _ => a.abs(),
                            }
                        }
                        "min" | "max" => {
                            arity(2, self)?;
                            let b = args.pop().expect("two arguments");
                            let a = args.pop().expect("two arguments");
                            if name == "min" { a.min(b) } else { a.max(b) }
                        }
                        _ => {
                            self.pos = start;
                            return Err(self.error(&format!("unknown function `{name}`")));
                        }
                    };
                    Ok(f)
                } else if name == "pi" {
                    Ok(Scalar::Const(std::f64::consts::PI))
                } else {
                    Ok(p(name))
                }
            }
            _ => Err(self.error("expected a number, a parameter name or `(`")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_evaluates_with_precedence() {
        let mut e = Scalar::parse("width / 2 - inset * 3 + -1").unwrap();
        e.resolve(&["width".into(), "inset".into()]).unwrap();
        assert_eq!(e.value(&[4.0, 0.5]), 4.0 / 2.0 - 0.5 * 3.0 - 1.0);
        let e = Scalar::parse("max(1, 2) * cos(pi) + sqrt(16) - 1e-1").unwrap();
        assert!((e.value(&[]) - (-2.0 + 4.0 - 0.1)).abs() < 1e-12);
    }

    #[test]
    fn errors_name_the_column() {
        let err = Scalar::parse("width * (2 + ").unwrap_err().to_string();
        assert!(err.contains("column 14"), "{err}");
        let err = Scalar::parse("foo(1)").unwrap_err().to_string();
        assert!(err.contains("unknown function `foo`"), "{err}");
        let mut e = Scalar::parse("depth").unwrap();
        let err = e.resolve(&["width".into()]).unwrap_err().to_string();
        assert!(err.contains("depth"), "{err}");
    }

    #[test]
    fn exp_and_ln_are_functions() {
        let mut e = Scalar::parse("exp(ln(r)) + ln(exp(1))").unwrap();
        e.resolve(&["r".into()]).unwrap();
        assert!((e.value(&[0.3]) - 1.3).abs() < 1e-12);
        assert_eq!(e.to_string(), "(exp(ln($0)) + ln(exp(1)))");
    }

    #[test]
    fn long_and_deep_expressions_are_refused_not_overflowed() {
        // Issue 19: a 9,001-term sum and 10,000 nested parentheses overflowed the stack.
        let sum = vec!["r"; 9001].join("+");
        let err = Scalar::parse(&sum).unwrap_err().to_string();
        assert!(
            err.contains("expression length") && err.contains("4096"),
            "{err}"
        );
        let sum = vec!["r"; 100].join("+");
        let err = Scalar::parse(&sum).unwrap_err().to_string();
        assert!(err.contains("nesting depth"), "{err}");
        let nested = format!("{}r{}", "(".repeat(1000), "+0)".repeat(1000));
        let err = Scalar::parse(&nested).unwrap_err().to_string();
        assert!(err.contains("nesting depth"), "{err}");
        let signs = format!("{}r", "-".repeat(3000));
        assert!(Scalar::parse(&signs).is_err());
        assert!(Scalar::parse(&vec!["r"; 60].join("+")).is_ok());
    }

    #[test]
    fn builder_folds_constants() {
        let s = Scalar::from(2.0) * 3.0 + 1.0;
        assert_eq!(s, Scalar::Const(7.0));
        let s = p("a") * 2.0;
        assert!(matches!(s, Scalar::Binary(BinaryOp::Mul, _, _)));
    }
}
