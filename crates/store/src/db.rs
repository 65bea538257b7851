//! One connection to either database, SQLite or PostgreSQL, behind the same three calls, so
//! that every statement of the store is written once: `execute`, `query` (rows as [`Value`]s)
//! and `batch`. Statements use SQLite's numbered placeholders `?1, ?2, ...`, turned into
//! PostgreSQL's `$1, $2, ...` for a PostgreSQL connection; types are kept to what both agree
//! on (TEXT, BIGINT; booleans as 0/1).

/// A value bound to a placeholder or read from a column.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// TEXT.
    Text(String),
    /// BIGINT (SQLite INTEGER).
    Int(i64),
    /// NULL.
    Null,
}

impl Value {
    /// The text, or `""` for any other value.
    pub fn text(&self) -> String {
        match self {
            Value::Text(t) => t.clone(),
            _ => String::new(),
        }
    }

    /// The integer, or 0 for any other value.
    pub fn int(&self) -> i64 {
        match self {
            Value::Int(i) => *i,
            _ => 0,
        }
    }

    /// The integer, `None` for NULL.
    pub fn opt_int(&self) -> Option<i64> {
        match self {
            Value::Int(i) => Some(*i),
            _ => None,
        }
    }
}

impl From<&str> for Value {
    fn from(v: &str) -> Self {
        Value::Text(v.to_string())
    }
}

impl From<String> for Value {
    fn from(v: String) -> Self {
        Value::Text(v)
    }
}

impl From<&String> for Value {
    fn from(v: &String) -> Self {
        Value::Text(v.clone())
    }
}

impl From<i64> for Value {
    fn from(v: i64) -> Self {
        Value::Int(v)
    }
}

impl From<u32> for Value {
    fn from(v: u32) -> Self {
        Value::Int(i64::from(v))
    }
}

impl From<bool> for Value {
    fn from(v: bool) -> Self {
        Value::Int(i64::from(v))
    }
}

impl From<Option<bool>> for Value {
    fn from(v: Option<bool>) -> Self {
        v.map_or(Value::Null, Value::from)
    }
}

/// A database failure.
#[derive(Debug, thiserror::Error)]
pub enum DbError {
    /// SQLite's.
    #[error(transparent)]
    Sqlite(#[from] rusqlite::Error),
    /// PostgreSQL's.
    #[error(transparent)]
    Postgres(#[from] postgres::Error),
    /// A column of a type the store does not use.
    #[error("column {0} has a type the store does not use")]
    Type(String),
}

/// Which database.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dialect {
    /// SQLite (the embedded index).
    Sqlite,
    /// PostgreSQL (a lab's shared history).
    Postgres,
}

/// An open connection.
pub enum Conn {
    /// An embedded SQLite file.
    Sqlite(rusqlite::Connection),
    /// A PostgreSQL server.
    Postgres(postgres::Client),
}

impl std::fmt::Debug for Conn {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Conn::Sqlite(_) => "Conn::Sqlite",
            Conn::Postgres(_) => "Conn::Postgres",
        })
    }
}

/// `?N` placeholders as `$N` (no statement of the store has a `?` inside a string literal).
fn postgres_placeholders(sql: &str) -> String {
    let mut out = String::with_capacity(sql.len());
    let mut chars = sql.chars().peekable();
    while let Some(c) = chars.next() {
        if c == '?' && chars.peek().is_some_and(char::is_ascii_digit) {
            out.push('$');
        } else {
            out.push(c);
        }
    }
    out
}

impl Conn {
    /// Which database this is.
    pub fn dialect(&self) -> Dialect {
        match self {
            Conn::Sqlite(_) => Dialect::Sqlite,
            Conn::Postgres(_) => Dialect::Postgres,
        }
    }

    /// Runs statements without parameters (schema, transactions).
    pub fn batch(&mut self, sql: &str) -> Result<(), DbError> {
        match self {
            Conn::Sqlite(c) => c.execute_batch(sql)?,
            Conn::Postgres(c) => c.batch_execute(sql)?,
        }
        Ok(())
    }

    /// Runs one statement; the number of rows it changed.
    pub fn execute(&mut self, sql: &str, params: &[Value]) -> Result<u64, DbError> {
        match self {
            Conn::Sqlite(c) => {
                let mut statement = c.prepare_cached(sql)?;
                let bound = params.iter().map(sqlite_value);
                Ok(statement.execute(rusqlite::params_from_iter(bound))? as u64)
            }
            Conn::Postgres(c) => {
                let sql = postgres_placeholders(sql);
                let holders = PgParams::new(params);
                Ok(c.execute(sql.as_str(), &holders.refs())?)
            }
        }
    }

    /// Runs a query; its rows, each a value per column.
    pub fn query(&mut self, sql: &str, params: &[Value]) -> Result<Vec<Vec<Value>>, DbError> {
        match self {
            Conn::Sqlite(c) => {
                let mut statement = c.prepare_cached(sql)?;
                let columns = statement.column_count();
                let bound = params.iter().map(sqlite_value);
                let mut rows = statement.query(rusqlite::params_from_iter(bound))?;
                let mut out = Vec::new();
                while let Some(row) = rows.next()? {
                    let mut values = Vec::with_capacity(columns);
                    for i in 0..columns {
                        values.push(match row.get_ref(i)? {
                            rusqlite::types::ValueRef::Null => Value::Null,
                            rusqlite::types::ValueRef::Integer(v) => Value::Int(v),
                            rusqlite::types::ValueRef::Text(t) => {
                                Value::Text(String::from_utf8_lossy(t).into_owned())
                            }
                            _ => return Err(DbError::Type(i.to_string())),
                        });
                    }
                    out.push(values);
                }
                Ok(out)
            }
            Conn::Postgres(c) => {
                let sql = postgres_placeholders(sql);
                let holders = PgParams::new(params);
                let rows = c.query(sql.as_str(), &holders.refs())?;
                let mut out = Vec::with_capacity(rows.len());
                for row in rows {
                    let mut values = Vec::with_capacity(row.len());
                    for (i, column) in row.columns().iter().enumerate() {
                        use postgres::types::Type;
                        let value = match *column.type_() {
                            Type::TEXT | Type::VARCHAR | Type::NAME => row
                                .get::<_, Option<String>>(i)
                                .map_or(Value::Null, Value::Text),
                            Type::INT8 => {
                                row.get::<_, Option<i64>>(i).map_or(Value::Null, Value::Int)
                            }
                            Type::INT4 => row
                                .get::<_, Option<i32>>(i)
                                .map_or(Value::Null, |v| Value::Int(i64::from(v))),
                            _ => return Err(DbError::Type(column.name().to_string())),
                        };
                        values.push(value);
                    }
                    out.push(values);
                }
                Ok(out)
            }
        }
    }
}

fn sqlite_value(value: &Value) -> rusqlite::types::Value {
    match value {
        Value::Text(t) => rusqlite::types::Value::Text(t.clone()),
        Value::Int(i) => rusqlite::types::Value::Integer(*i),
        Value::Null => rusqlite::types::Value::Null,
    }
}

/// Owned PostgreSQL parameters (NULL as a typed `Option`).
struct PgParams {
    values: Vec<Box<dyn postgres::types::ToSql + Sync>>,
}

impl PgParams {
    fn new(params: &[Value]) -> Self {
        PgParams {
            values: params
                .iter()
                .map(|v| -> Box<dyn postgres::types::ToSql + Sync> {
                    match v {
                        Value::Text(t) => Box::new(t.clone()),
                        Value::Int(i) => Box::new(*i),
                        Value::Null => Box::new(None::<i64>),
                    }
                })
                .collect(),
        }
    }

    fn refs(&self) -> Vec<&(dyn postgres::types::ToSql + Sync)> {
        self.values.iter().map(|b| b.as_ref()).collect()
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn placeholders_are_numbered_for_postgres() {
        assert_eq!(
            super::postgres_placeholders("SELECT a FROM t WHERE b = ?1 AND (c < ?2 OR d = ?12)"),
            "SELECT a FROM t WHERE b = $1 AND (c < $2 OR d = $12)"
        );
    }
}
