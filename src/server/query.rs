//! Strict parsing of query strings and path ids, with errors naming the parameter.

use std::collections::HashMap;
use std::str::FromStr;

use super::error::ApiError;

/// Query parameters, each taken at most once; whatever is left over is an error. As an
/// extractor it refuses a parameter given twice (422): a silent choice between two values
/// would answer a question the caller did not ask.
pub struct QueryParams {
    params: HashMap<String, String>,
}

impl QueryParams {
    pub fn new(params: HashMap<String, String>) -> Self {
        Self { params }
    }

    /// Parse a raw query string (percent-decoded, `+` as space).
    pub fn parse(raw: &str) -> Result<Self, ApiError> {
        let pairs: Vec<(String, String)> = serde_urlencoded::from_str(raw)
            .map_err(|e| ApiError::malformed(format!("the query string is not valid: {e}")))?;
        let mut params = HashMap::with_capacity(pairs.len());
        for (name, value) in pairs {
            if params.insert(name.clone(), value).is_some() {
                return Err(ApiError::invalid(
                    name.clone(),
                    format!("query parameter '{name}' is given more than once"),
                ));
            }
        }
        Ok(Self { params })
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

/// The API's handlers take their query as JSON errors; the pages wrap it (`pages::PageQuery`)
/// to answer with a page.
impl<S: Send + Sync> axum::extract::FromRequestParts<S> for QueryParams {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut axum::http::request::Parts, _: &S) -> Result<Self, Self::Rejection> {
        QueryParams::parse(parts.uri.query().unwrap_or(""))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_parameter_given_twice_is_refused() {
        let error = QueryParams::parse("method=m1&limit=5&method=m2").err().expect("refused");
        assert_eq!(error.field.as_deref(), Some("method"));
        let mut q = QueryParams::parse("method=m1&outcome=captured&x=a%20b+c").unwrap();
        assert_eq!(q.take::<String>("x").unwrap().as_deref(), Some("a b c"));
        assert_eq!(q.take::<String>("method").unwrap().as_deref(), Some("m1"));
        assert!(q.finish().is_err(), "outcome was not taken");
    }
}
