//! Strict parsing of query strings and path ids, with errors naming the parameter.

use std::collections::HashMap;
use std::str::FromStr;

use super::error::ApiError;

/// Query parameters, each taken at most once; whatever is left over is an error.
pub struct QueryParams {
    params: HashMap<String, String>,
}

impl QueryParams {
    pub fn new(params: HashMap<String, String>) -> Self {
        Self { params }
    }

    pub fn take<T: FromStr>(&mut self, name: &str) -> Result<Option<T>, ApiError>
    where
        T::Err: std::fmt::Display,
    {
        match self.params.remove(name) {
            None => Ok(None),
            Some(raw) => raw.parse::<T>().map(Some).map_err(|e| ApiError::invalid(name, format!("'{raw}': {e}"))),
        }
    }

    /// `limit`, 1..=max, default `default`.
    pub fn limit(&mut self, default: u32, max: u32) -> Result<u32, ApiError> {
        let limit = self.take::<u32>("limit")?.unwrap_or(default);
        if limit == 0 || limit > max {
            return Err(ApiError::invalid("limit", format!("must be between 1 and {max}, got {limit}")));
        }
        Ok(limit)
    }

    /// Reject parameters nobody took.
    pub fn finish(self) -> Result<(), ApiError> {
        match self.params.into_keys().min() {
            Some(name) => Err(ApiError::invalid(name.clone(), format!("unknown query parameter '{name}'"))),
            None => Ok(()),
        }
    }
}

/// A typed id from the path; anything else is an unknown id (404).
pub fn path_id<T: FromStr>(raw: &str) -> Result<T, ApiError>
where
    T::Err: std::fmt::Display,
{
    raw.parse::<T>().map_err(|e| ApiError::not_found(format!("no such id: {e}")))
}
