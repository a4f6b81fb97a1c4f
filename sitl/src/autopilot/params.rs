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

#[cfg(test)]
mod tests {
    use super::*;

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
