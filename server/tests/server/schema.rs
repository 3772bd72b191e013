//! The two engines' migrations kept in step (issue 18): `migrations/sqlite` and
//! `migrations/postgres` have the same versions, and migrated they give the same tables with
//! the same columns (order, type, nullability, default), keys, unique sets and indexes.

use std::collections::{BTreeMap, BTreeSet};

use paracal::http::db::{self, Db, Engine};

#[test]
fn both_engines_have_the_same_migrations() {
    let list = |engine| -> Vec<(i64, String)> {
        db::migrator(engine)
            .iter()
            .map(|m| (m.version, m.description.to_string()))
            .collect()
    };
    let sqlite = list(Engine::Sqlite);
    assert!(sqlite.len() >= 8, "{sqlite:?}");
    assert_eq!(sqlite, list(Engine::Postgres));
}

/// (column, type, not null, default)
type Column = (String, String, bool, Option<String>);

/// What a schema is made of, in words both engines can be brought to.
#[derive(Debug, Default, PartialEq, Eq)]
struct Schema {
    /// table -> its columns in order
    columns: BTreeMap<String, Vec<Column>>,
    /// (table, column, referenced table, referenced column, on delete)
    foreign_keys: BTreeSet<(String, String, String, String, String)>,
    /// (table, columns) of every primary key and unique constraint or index
    unique: BTreeSet<(String, String)>,
    /// names of the indexes the migrations create
    indexes: BTreeSet<String>,
}

async fn sqlite_schema(db: &Db) -> Schema {
    let tables: Vec<(String,)> = sqlx::query_as(
        "SELECT name FROM sqlite_master WHERE type = 'table'
         AND name NOT LIKE 'sqlite_%' AND name NOT LIKE '\\_%' ESCAPE '\\' ORDER BY name",
    )
    .fetch_all(db)
    .await
    .unwrap();
    let mut s = Schema::default();
    for (t,) in tables {
        let cols: Vec<(String, String, i64, Option<String>, i64)> = sqlx::query_as(
            "SELECT name, type, \"notnull\", dflt_value, pk FROM pragma_table_info($1)
             ORDER BY cid",
        )
        .bind(&t)
        .fetch_all(db)
        .await
        .unwrap();
        let mut pk: Vec<(i64, String)> = Vec::new();
        let mut out = Vec::new();
        for (name, ty, notnull, default, key) in cols {
            if key > 0 {
                pk.push((key, name.clone()));
            }
            let ty = match ty.as_str() {
                "INTEGER" => "integer",
                "REAL" => "real",
                "TEXT" => "text",
                other => panic!("{t}.{name}: type {other} has no PostgreSQL twin rule"),
            };
            out.push((name, ty.to_string(), notnull == 1 || key > 0, default));
        }
        pk.sort();
        if !pk.is_empty() {
            let names: Vec<String> = pk.into_iter().map(|(_, n)| n).collect();
            s.unique.insert((t.clone(), names.join(",")));
        }
        s.columns.insert(t.clone(), out);
        let fks: Vec<(String, String, String, String)> = sqlx::query_as(
            "SELECT \"table\", \"from\", \"to\", on_delete FROM pragma_foreign_key_list($1)",
        )
        .bind(&t)
        .fetch_all(db)
        .await
        .unwrap();
        for (to, from, to_col, on_delete) in fks {
            s.foreign_keys
                .insert((t.clone(), from, to, to_col, on_delete.to_lowercase()));
        }
        let indexes: Vec<(String, String)> =
            sqlx::query_as("SELECT name, origin FROM pragma_index_list($1) WHERE \"unique\" = 1")
                .bind(&t)
                .fetch_all(db)
                .await
                .unwrap();
        for (index, _) in indexes {
            let cols: Vec<(String,)> =
                sqlx::query_as("SELECT name FROM pragma_index_info($1) ORDER BY seqno")
                    .bind(&index)
                    .fetch_all(db)
                    .await
                    .unwrap();
            let names: Vec<String> = cols.into_iter().map(|(c,)| c).collect();
            s.unique.insert((t.clone(), names.join(",")));
        }
    }
    let named: Vec<(String,)> =
        sqlx::query_as("SELECT name FROM sqlite_master WHERE type = 'index' AND sql IS NOT NULL")
            .fetch_all(db)
            .await
            .unwrap();
    s.indexes = named.into_iter().map(|(n,)| n).collect();
    s
}

async fn postgres_schema(db: &Db) -> Schema {
    let cols: Vec<(String, String, String, String, Option<String>)> = sqlx::query_as(
        "SELECT c.table_name::TEXT, c.column_name::TEXT, c.data_type::TEXT,
            c.is_nullable::TEXT, c.column_default::TEXT
         FROM information_schema.columns c JOIN information_schema.tables t
           ON t.table_schema = c.table_schema AND t.table_name = c.table_name
         WHERE c.table_schema = current_schema() AND t.table_type = 'BASE TABLE'
           AND c.table_name NOT LIKE '\\_%'
         ORDER BY c.table_name, c.ordinal_position",
    )
    .fetch_all(db)
    .await
    .unwrap();
    let mut s = Schema::default();
    for (t, name, ty, nullable, default) in cols {
        let ty = match ty.as_str() {
            "bigint" => "integer",
            "double precision" => "real",
            "text" => "text",
            other => panic!("{t}.{name}: type {other} has no SQLite twin rule"),
        };
        // '' and 0 as SQLite writes them: PostgreSQL adds the literal's type.
        let default = default.map(|d| d.trim_end_matches("::text").to_string());
        s.columns
            .entry(t)
            .or_default()
            .push((name, ty.to_string(), nullable == "NO", default));
    }
    let fks: Vec<(String, String, String, String, String)> = sqlx::query_as(
        "SELECT c.conrelid::regclass::TEXT, a.attname::TEXT, c.confrelid::regclass::TEXT,
            af.attname::TEXT, c.confdeltype::TEXT
         FROM pg_constraint c
         JOIN pg_attribute a ON a.attrelid = c.conrelid AND a.attnum = c.conkey[1]
         JOIN pg_attribute af ON af.attrelid = c.confrelid AND af.attnum = c.confkey[1]
         WHERE c.contype = 'f' AND c.connamespace = current_schema()::regnamespace",
    )
    .fetch_all(db)
    .await
    .unwrap();
    for (t, col, to, to_col, del) in fks {
        let del = match del.as_str() {
            "c" => "cascade",
            "a" => "no action",
            other => panic!("{t}.{col}: on delete {other}"),
        };
        s.foreign_keys.insert((t, col, to, to_col, del.to_string()));
    }
    let unique: Vec<(String, String)> = sqlx::query_as(
        "SELECT t.relname::TEXT, string_agg(a.attname::TEXT, ',' ORDER BY k.ord)
         FROM pg_index i
         JOIN pg_class t ON t.oid = i.indrelid
         CROSS JOIN LATERAL unnest(i.indkey) WITH ORDINALITY AS k(attnum, ord)
         JOIN pg_attribute a ON a.attrelid = t.oid AND a.attnum = k.attnum
         WHERE i.indisunique AND t.relnamespace = current_schema()::regnamespace
           AND t.relname NOT LIKE '\\_%'
         GROUP BY t.relname, i.indexrelid",
    )
    .fetch_all(db)
    .await
    .unwrap();
    s.unique = unique.into_iter().collect();
    // The indexes the migrations name (those of keys and unique constraints are PostgreSQL's).
    let named: Vec<(String,)> = sqlx::query_as(
        "SELECT i.relname::TEXT FROM pg_index x
         JOIN pg_class i ON i.oid = x.indexrelid
         JOIN pg_class t ON t.oid = x.indrelid
         WHERE t.relnamespace = current_schema()::regnamespace AND t.relname NOT LIKE '\\_%'
           AND NOT EXISTS (SELECT 1 FROM pg_constraint c WHERE c.conindid = x.indexrelid)",
    )
    .fetch_all(db)
    .await
    .unwrap();
    s.indexes = named.into_iter().map(|(n,)| n).collect();
    s
}

#[tokio::test]
async fn both_engines_migrate_to_the_same_schema() {
    if !super::engine::postgres() {
        eprintln!(
            "both_engines_migrate_to_the_same_schema: runs with PARACAL_TEST_ENGINE=postgres \
             (scripts/test-all does); this run has SQLite only"
        );
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let sqlite = db::connect(
        &format!("sqlite://{}", dir.path().join("a.db").display()),
        2,
    )
    .await
    .unwrap();
    db::migrate(&sqlite).await.unwrap();
    let postgres = db::connect(&super::engine::new_database(dir.path()), 2)
        .await
        .unwrap();
    db::migrate(&postgres).await.unwrap();
    let (a, b) = (
        sqlite_schema(&sqlite).await,
        postgres_schema(&postgres).await,
    );
    assert!(a.columns.len() >= 14, "{:?}", a.columns.keys());
    assert_eq!(a.columns, b.columns, "columns");
    assert_eq!(a.foreign_keys, b.foreign_keys, "foreign keys");
    assert_eq!(a.unique, b.unique, "keys and unique sets");
    assert_eq!(a.indexes, b.indexes, "indexes");
}
