//! The URScript commands egopat3d sends (`movel`, `speedl`, `stopl`): their exact text, and the
//! line parser the fake controller executes them with (anything else is rejected with a reason).

use std::fmt;

use crate::pose::Pose;

/// One motion command, as one line of URScript.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Command {
    /// `movel(p[x,y,z,rx,ry,rz], a=A, v=V)`: a straight Cartesian line, trapezoidal speed.
    MoveL {
        /// The target TCP pose.
        pose: Pose,
        /// Tool acceleration (m/s^2).
        a: f64,
        /// Tool speed (m/s).
        v: f64,
    },
    /// `speedl([vx,vy,vz,wx,wy,wz], A, T)`: a Cartesian velocity reached with acceleration A,
    /// held for T seconds, then decelerated to rest.
    SpeedL {
        /// Tool velocity: linear (m/s), angular (rad/s).
        xd: [f64; 6],
        /// Tool acceleration (m/s^2).
        a: f64,
        /// Time before it stops by itself (s).
        t: f64,
    },
    /// `stopl(A)`: decelerate the tool to rest.
    StopL {
        /// Tool deceleration (m/s^2).
        a: f64,
    },
}

/// A number as the lines carry it: ten decimals (a rotation of pi survives the round trip),
/// trailing zeros dropped, no `-0`.
pub fn num(x: f64) -> String {
    let s = format!("{x:.10}");
    let s = s.trim_end_matches('0');
    let s = if s.ends_with('.') {
        format!("{s}0")
    } else {
        s.to_string()
    };
    if s == "-0.0" { "0.0".into() } else { s }
}

fn list(v: &[f64]) -> String {
    v.iter().map(|x| num(*x)).collect::<Vec<_>>().join(",")
}

impl fmt::Display for Command {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Command::MoveL { pose, a, v } => write!(
                f,
                "movel(p[{}], a={}, v={})",
                list(&pose.to_array()),
                num(*a),
                num(*v)
            ),
            Command::SpeedL { xd, a, t } => {
                write!(f, "speedl([{}], {}, {})", list(xd), num(*a), num(*t))
            }
            Command::StopL { a } => write!(f, "stopl({})", num(*a)),
        }
    }
}

/// Why a URScript line was not executed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("URScript line {line:?} rejected: {reason}")]
pub struct ScriptError {
    /// The line (trimmed, at most 200 characters).
    pub line: String,
    /// Why.
    pub reason: String,
}

#[derive(Debug, PartialEq)]
enum Value {
    Num(f64),
    List(Vec<f64>),
    Pose(Vec<f64>),
}

struct Parser<'a> {
    s: &'a [u8],
    i: usize,
}

impl Parser<'_> {
    fn ws(&mut self) {
        while self.i < self.s.len() && self.s[self.i].is_ascii_whitespace() {
            self.i += 1;
        }
    }

    fn eat(&mut self, c: u8) -> bool {
        self.ws();
        if self.s.get(self.i) == Some(&c) {
            self.i += 1;
            true
        } else {
            false
        }
    }

    fn ident(&mut self) -> Option<&str> {
        self.ws();
        let start = self.i;
        while self.i < self.s.len()
            && (self.s[self.i].is_ascii_alphanumeric() || self.s[self.i] == b'_')
        {
            self.i += 1;
        }
        (self.i > start)
            .then(|| std::str::from_utf8(&self.s[start..self.i]).ok())
            .flatten()
    }

    fn number(&mut self) -> Result<f64, String> {
        self.ws();
        let start = self.i;
        while self.i < self.s.len()
            && matches!(
                self.s[self.i],
                b'0'..=b'9' | b'.' | b'-' | b'+' | b'e' | b'E'
            )
        {
            self.i += 1;
        }
        let text = std::str::from_utf8(&self.s[start..self.i]).unwrap_or("");
        let x: f64 = text
            .parse()
            .map_err(|_| format!("expected a number at byte {start}"))?;
        if !x.is_finite() {
            return Err(format!("non-finite number at byte {start}"));
        }
        Ok(x)
    }

    fn numbers(&mut self) -> Result<Vec<f64>, String> {
        let mut v = Vec::new();
        if self.eat(b']') {
            return Ok(v);
        }
        loop {
            v.push(self.number()?);
            if self.eat(b']') {
                return Ok(v);
            }
            if !self.eat(b',') {
                return Err(format!("expected ',' or ']' at byte {}", self.i));
            }
        }
    }

    fn value(&mut self) -> Result<Value, String> {
        self.ws();
        if self.eat(b'[') {
            return Ok(Value::List(self.numbers()?));
        }
        if self.s.get(self.i) == Some(&b'p') {
            self.i += 1;
            if !self.eat(b'[') {
                return Err(format!("expected '[' after 'p' at byte {}", self.i));
            }
            return Ok(Value::Pose(self.numbers()?));
        }
        Ok(Value::Num(self.number()?))
    }

    /// The arguments of a call: (name if given, value).
    fn args(&mut self) -> Result<Vec<(Option<String>, Value)>, String> {
        let mut out = Vec::new();
        if self.eat(b')') {
            return Ok(out);
        }
        loop {
            let save = self.i;
            let word = self.ident().map(str::to_string);
            let name = match word {
                Some(n) if self.eat(b'=') => Some(n),
                _ => {
                    self.i = save;
                    None
                }
            };
            out.push((name, self.value()?));
            if self.eat(b')') {
                return Ok(out);
            }
            if !self.eat(b',') {
                return Err(format!("expected ',' or ')' at byte {}", self.i));
            }
        }
    }
}

/// Binds positional and named arguments to the parameter names of a function.
fn bind(args: Vec<(Option<String>, Value)>, params: &[&str]) -> Result<Vec<Option<Value>>, String> {
    let mut out: Vec<Option<Value>> = params.iter().map(|_| None).collect();
    let mut named = false;
    for (k, (name, value)) in args.into_iter().enumerate() {
        let slot = match name {
            Some(n) => {
                named = true;
                params
                    .iter()
                    .position(|p| *p == n)
                    .ok_or(format!("unknown argument '{n}'"))?
            }
            None if named => return Err("positional argument after a named one".into()),
            None if k < params.len() => k,
            None => return Err(format!("too many arguments (at most {})", params.len())),
        };
        if out[slot].replace(value).is_some() {
            return Err(format!("argument '{}' given twice", params[slot]));
        }
    }
    Ok(out)
}

fn scalar(v: Option<Value>, name: &str, default: Option<f64>) -> Result<f64, String> {
    match v {
        Some(Value::Num(x)) => Ok(x),
        Some(_) => Err(format!("'{name}' must be a number")),
        None => default.ok_or(format!("missing argument '{name}'")),
    }
}

fn six(v: Option<Value>, name: &str, pose: bool) -> Result<[f64; 6], String> {
    let list = match (v, pose) {
        (Some(Value::Pose(l)), true) | (Some(Value::List(l)), false) => l,
        (None, _) => return Err(format!("missing argument '{name}'")),
        _ if pose => return Err(format!("'{name}' must be a pose p[x,y,z,rx,ry,rz]")),
        _ => return Err(format!("'{name}' must be a list [6 numbers]")),
    };
    <[f64; 6]>::try_from(list.as_slice())
        .map_err(|_| format!("'{name}' needs 6 numbers, got {}", list.len()))
}

fn positive(x: f64, name: &str) -> Result<f64, String> {
    if x > 0.0 {
        Ok(x)
    } else {
        Err(format!("'{name}' must be > 0, got {x}"))
    }
}

/// Parses one line of URScript into a [`Command`], or says why it is not one egopat3d runs.
pub fn parse_line(line: &str) -> Result<Command, ScriptError> {
    let trimmed = line.trim();
    parse(trimmed).map_err(|reason| ScriptError {
        line: trimmed.chars().take(200).collect(),
        reason,
    })
}

fn parse(line: &str) -> Result<Command, String> {
    if line.is_empty() {
        return Err("empty line".into());
    }
    let mut p = Parser {
        s: line.as_bytes(),
        i: 0,
    };
    let name = p.ident().ok_or("expected a function name")?.to_string();
    let not_ours =
        || format!("'{name}' is not a command this controller runs (movel, speedl, stopl)");
    if !["movel", "speedl", "stopl"].contains(&name.as_str()) {
        return Err(not_ours());
    }
    if !p.eat(b'(') {
        return Err(format!("'{name}' is not a call"));
    }
    let args = p.args()?;
    p.ws();
    if p.i != line.len() {
        return Err(format!("unexpected text after the call at byte {}", p.i));
    }
    let cmd = match name.as_str() {
        "movel" => {
            let mut v = bind(args, &["pose", "a", "v", "t", "r"])?.into_iter();
            let pose = six(v.next().flatten(), "pose", true)?;
            let a = positive(scalar(v.next().flatten(), "a", Some(1.2))?, "a")?;
            let vel = positive(scalar(v.next().flatten(), "v", Some(0.25))?, "v")?;
            for n in ["t", "r"] {
                if scalar(v.next().flatten(), n, Some(0.0))? != 0.0 {
                    return Err(format!("'{n}' other than 0 is not supported"));
                }
            }
            Command::MoveL {
                pose: Pose::from_array(pose),
                a,
                v: vel,
            }
        }
        "speedl" => {
            let mut v = bind(args, &["xd", "a", "t"])?.into_iter();
            let xd = six(v.next().flatten(), "xd", false)?;
            let a = positive(scalar(v.next().flatten(), "a", None)?, "a")?;
            let t = positive(scalar(v.next().flatten(), "t", None)?, "t")?;
            Command::SpeedL { xd, a, t }
        }
        "stopl" => {
            let mut v = bind(args, &["a"])?.into_iter();
            let a = positive(scalar(v.next().flatten(), "a", None)?, "a")?;
            Command::StopL { a }
        }
        _ => return Err(not_ours()),
    };
    Ok(cmd)
}
