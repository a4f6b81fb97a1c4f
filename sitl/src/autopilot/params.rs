//! The autopilot's parameter table, under the real autopilots' names, served over the MAVLink
//! parameter protocol. Values are checked against a range before they are taken.

/// One parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    pub name: &'static str,
    pub value: f64,
    pub min: f64,
    pub max: f64,
    /// Integer parameters travel as MAV_PARAM_TYPE_INT32 (C-cast into the float field).
    pub integer: bool,
}

/// Ordered table of parameters (the index is the MAVLink param_index).
#[derive(Debug, Clone, Default)]
pub struct ParamTable {
    params: Vec<Param>,
}

/// Why a PARAM_SET was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error("unknown parameter {0}")]
    Unknown(String),
    #[error("{name}: {value} is outside [{min}, {max}]")]
    OutOfRange {
        name: String,
        value: f64,
        min: f64,
        max: f64,
    },
}

impl ParamTable {
    pub fn new(params: Vec<Param>) -> Self {
        ParamTable { params }
    }

    pub fn len(&self) -> usize {
        self.params.len()
    }

    pub fn is_empty(&self) -> bool {
        self.params.is_empty()
    }

    pub fn get(&self, name: &str) -> Option<f64> {
        self.params.iter().find(|p| p.name == name).map(|p| p.value)
    }

    /// The value of a parameter every personality defines (a missing one is a programming error).
    pub fn value(&self, name: &str) -> f64 {
        self.get(name)
            .unwrap_or_else(|| panic!("parameter {name} is not defined"))
    }

    pub fn by_index(&self, i: usize) -> Option<&Param> {
        self.params.get(i)
    }

    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.params.iter().position(|p| p.name == name)
    }

    pub fn iter(&self) -> impl Iterator<Item = &Param> {
        self.params.iter()
    }

    /// Set a parameter after checking it; returns its index.
    pub fn set(&mut self, name: &str, value: f64) -> Result<usize, ParamError> {
        let i = self
            .index_of(name)
            .ok_or_else(|| ParamError::Unknown(name.to_string()))?;
        let p = &mut self.params[i];
        if !value.is_finite() || value < p.min || value > p.max {
            return Err(ParamError::OutOfRange {
                name: name.to_string(),
                value,
                min: p.min,
                max: p.max,
            });
        }
        p.value = if p.integer { value.round() } else { value };
        Ok(i)
    }
}

/// Shorthand for a real-valued parameter.
pub fn real(name: &'static str, value: f64, min: f64, max: f64) -> Param {
    Param {
        name,
        value,
        min,
        max,
        integer: false,
    }
}

/// Shorthand for an integer parameter.
pub fn int(name: &'static str, value: f64, min: f64, max: f64) -> Param {
    Param {
        name,
        value,
        min,
        max,
        integer: true,
    }
}

/// `NAME=VALUE` as `wind-sitl --param` takes it.
pub fn parse_assignment(arg: &str) -> Result<(String, f64), String> {
    let (name, value) = arg
        .split_once('=')
        .ok_or_else(|| format!("--param `{arg}`: expected NAME=VALUE"))?;
    let v = value
        .trim()
        .parse::<f64>()
        .map_err(|_| format!("--param `{arg}`: `{value}` is not a number"))?;
    Ok((name.trim().to_string(), v))
}

/// A parameter file: Mission Planner / MAVProxy `.parm` lines (`NAME VALUE` or `NAME,VALUE`) or
/// QGroundControl's tab-separated `SYSID COMPID NAME VALUE TYPE`; `#` starts a comment.
/// Errors name the line.
pub fn parse_param_file(text: &str) -> Result<Vec<(String, f64)>, String> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let fields: Vec<&str> = line
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|f| !f.is_empty())
            .collect();
        let (name, value) = match fields.as_slice() {
            [name, value] => (*name, *value),
            [_, _, name, value, _] => (*name, *value),
            _ => return Err(format!("line {}: expected NAME VALUE, got `{line}`", i + 1)),
        };
        let v = value
            .parse::<f64>()
            .map_err(|_| format!("line {}: {name}: `{value}` is not a number", i + 1))?;
        out.push((name.to_string(), v));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_parameter_files_and_assignments() {
        let parm = "# ArduCopter\nGUID_OPTIONS,8\nGUID_TIMEOUT 1.5  # seconds\n\n";
        assert_eq!(
            parse_param_file(parm).unwrap(),
            vec![("GUID_OPTIONS".into(), 8.0), ("GUID_TIMEOUT".into(), 1.5)]
        );
        let qgc = "# Vehicle-Id Component-Id Name Value Type\n1\t1\tMPC_THR_HOVER\t0.42\t9\n";
        assert_eq!(parse_param_file(qgc).unwrap(), vec![("MPC_THR_HOVER".into(), 0.42)]);
        assert_eq!(
            parse_param_file("A 1\nB\n").unwrap_err(),
            "line 2: expected NAME VALUE, got `B`"
        );
        assert!(parse_param_file("A x").unwrap_err().starts_with("line 1: A:"));
        assert_eq!(
            parse_assignment("GUID_OPTIONS=8").unwrap(),
            ("GUID_OPTIONS".into(), 8.0)
        );
        assert!(parse_assignment("GUID_OPTIONS").is_err());
        assert!(parse_assignment("GUID_OPTIONS=eight").is_err());
    }

    #[test]
    fn set_checks_range_and_rounds_integers() {
        let mut t = ParamTable::new(vec![real("A", 0.5, 0.0, 1.0), int("B", 0.0, 0.0, 255.0)]);
        assert!(t.set("A", 1.5).is_err());
        assert!(t.set("A", f64::NAN).is_err());
        assert!(matches!(t.set("C", 1.0), Err(ParamError::Unknown(_))));
        assert_eq!(t.set("B", 8.2), Ok(1));
        assert_eq!(t.get("B"), Some(8.0));
    }
}
