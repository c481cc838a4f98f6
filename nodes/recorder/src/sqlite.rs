//! Reading rosbag2's sqlite3 storage (`.db3`): the `topics` table names each topic and its
//! type, the `messages` table holds (topic_id, timestamp, data) rows. That is the layout every
//! rosbag2 version and Python rosbags' writer use; the `schema`, `metadata` and
//! `message_definitions` tables of newer files are not needed to decode boxpush's types.

use std::collections::{BTreeMap, VecDeque};
use std::path::Path;
use std::sync::Arc;

use rusqlite::{Connection, OpenFlags};

use crate::error::{BagError, Result};
use crate::reader::FoundTopic;

/// Rows fetched per query while iterating (keyset pagination keeps no statement open between
/// calls, so the iterator owns nothing that borrows the connection).
const PAGE_ROWS: i64 = 4096;

/// A topic row with its message statistics.
#[derive(Debug)]
pub(crate) struct TableTopic {
    pub id: i64,
    pub found: FoundTopic,
    pub start: Option<u64>,
    pub end: Option<u64>,
}

/// A `.db3` file, described.
#[derive(Debug)]
pub(crate) struct SqliteFile {
    path: Arc<Path>,
    topics: Vec<TableTopic>,
    topic_indexes: BTreeMap<i64, usize>,
}

fn sql_err(path: &Path) -> impl Fn(rusqlite::Error) -> BagError + '_ {
    move |source| BagError::Sqlite {
        path: path.to_path_buf(),
        source,
    }
}

fn open_connection(path: &Path) -> Result<Connection> {
    Connection::open_with_flags(
        path,
        OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(sql_err(path))
}

fn timestamp(path: &Path, value: i64) -> Result<u64> {
    u64::try_from(value).map_err(|_| {
        BagError::corrupt(
            path,
            0,
            format!("a message has the negative timestamp {value}"),
        )
    })
}

impl SqliteFile {
    /// Opens a database and reads its topics and their message counts and time ranges.
    pub(crate) fn open(path: &Path) -> Result<Self> {
        let err = sql_err(path);
        let conn = open_connection(path)?;
        let tables: Vec<String> = conn
            .prepare("SELECT name FROM sqlite_master WHERE type = 'table'")
            .and_then(|mut stmt| {
                stmt.query_map([], |row| row.get::<_, String>(0))?
                    .collect::<rusqlite::Result<Vec<_>>>()
            })
            .map_err(&err)?;
        if !["topics", "messages"]
            .iter()
            .all(|t| tables.iter().any(|have| have == t))
        {
            return Err(BagError::NotABag {
                path: path.to_path_buf(),
                reason: format!(
                    "an SQLite database without rosbag2's topics and messages tables (it has: {})",
                    tables.join(", ")
                ),
            });
        }
        let columns: Vec<String> = conn
            .prepare("PRAGMA table_info(topics)")
            .and_then(|mut stmt| {
                stmt.query_map([], |row| row.get::<_, String>(1))?
                    .collect::<rusqlite::Result<Vec<_>>>()
            })
            .map_err(&err)?;
        let hash_column = if columns.iter().any(|c| c == "type_description_hash") {
            "type_description_hash"
        } else {
            "''"
        };
        let mut stats: BTreeMap<i64, (u64, Option<u64>, Option<u64>)> = BTreeMap::new();
        let rows: Vec<(i64, i64, Option<i64>, Option<i64>)> = conn
            .prepare(
                "SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages \
                 GROUP BY topic_id",
            )
            .and_then(|mut stmt| {
                stmt.query_map([], |row| {
                    Ok((row.get(0)?, row.get(1)?, row.get(2)?, row.get(3)?))
                })?
                .collect()
            })
            .map_err(&err)?;
        for (topic_id, count, min, max) in rows {
            let min = min.map(|t| timestamp(path, t)).transpose()?;
            let max = max.map(|t| timestamp(path, t)).transpose()?;
            stats.insert(topic_id, (u64::try_from(count).unwrap_or(0), min, max));
        }
        let sql = format!(
            "SELECT id, name, type, serialization_format, {hash_column} FROM topics ORDER BY id"
        );
        let topic_rows: Vec<(i64, String, String, String, String)> = conn
            .prepare(&sql)
            .and_then(|mut stmt| {
                stmt.query_map([], |row| {
                    Ok((
                        row.get(0)?,
                        row.get(1)?,
                        row.get(2)?,
                        row.get(3)?,
                        row.get(4)?,
                    ))
                })?
                .collect()
            })
            .map_err(&err)?;
        if let Some(id) = stats
            .keys()
            .find(|id| !topic_rows.iter().any(|t| t.0 == **id))
        {
            return Err(BagError::corrupt(
                path,
                0,
                format!("messages name topic_id {id}, which the topics table lacks"),
            ));
        }
        let topics = topic_rows
            .into_iter()
            .map(|(id, name, typ, format, hash)| {
                let (count, start, end) = stats.get(&id).copied().unwrap_or((0, None, None));
                TableTopic {
                    id,
                    found: FoundTopic {
                        name,
                        type_name: typ,
                        serialization_format: format,
                        type_hash: hash,
                        count,
                    },
                    start,
                    end,
                }
            })
            .collect();
        Ok(Self {
            path: Arc::from(path),
            topics,
            topic_indexes: BTreeMap::new(),
        })
    }

    /// The topics found (once).
    pub(crate) fn take_topics(&mut self) -> Vec<TableTopic> {
        std::mem::take(&mut self.topics)
    }

    /// Where each topic id's messages go in the bag's topic list.
    pub(crate) fn set_topic_indexes(&mut self, indexes: BTreeMap<i64, usize>) {
        self.topic_indexes = indexes;
    }
}

/// A message row.
pub(crate) struct SqliteMessage {
    pub topic: usize,
    pub timestamp: u64,
    pub data: Vec<u8>,
}

/// Messages of one database in (timestamp, id) order.
pub(crate) struct SqliteStream<'a> {
    file: &'a SqliteFile,
    conn: Option<Connection>,
    buffer: VecDeque<(i64, i64, i64, Vec<u8>)>,
    /// The last (timestamp, id) returned, for the next page.
    after: Option<(i64, i64)>,
    exhausted: bool,
}

pub(crate) fn stream(file: &SqliteFile) -> SqliteStream<'_> {
    SqliteStream {
        file,
        conn: None,
        buffer: VecDeque::new(),
        after: None,
        exhausted: false,
    }
}

impl SqliteStream<'_> {
    pub(crate) fn path(&self) -> Arc<Path> {
        self.file.path.clone()
    }

    fn fill(&mut self) -> Result<()> {
        let path = &*self.file.path;
        let conn = match &self.conn {
            Some(conn) => conn,
            None => self.conn.insert(open_connection(path)?),
        };
        let (after_time, after_id) = self.after.unwrap_or((i64::MIN, i64::MIN));
        let rows: Vec<(i64, i64, i64, Vec<u8>)> = conn
            .prepare(
                "SELECT id, topic_id, timestamp, data FROM messages \
                 WHERE timestamp > ?1 OR (timestamp = ?1 AND id > ?2) \
                 ORDER BY timestamp, id LIMIT ?3",
            )
            .and_then(|mut stmt| {
                stmt.query_map((after_time, after_id, PAGE_ROWS), |row| {
                    Ok((row.get(0)?, row.get(1)?, row.get(2)?, row.get(3)?))
                })?
                .collect()
            })
            .map_err(sql_err(path))?;
        if (rows.len() as i64) < PAGE_ROWS {
            self.exhausted = true;
        }
        self.buffer.extend(rows);
        Ok(())
    }

    pub(crate) fn next(&mut self) -> Option<Result<SqliteMessage>> {
        if self.buffer.is_empty() && !self.exhausted {
            if let Err(err) = self.fill() {
                self.exhausted = true;
                return Some(Err(err));
            }
        }
        let (id, topic_id, time, data) = self.buffer.pop_front()?;
        self.after = Some((time, id));
        let path = &*self.file.path;
        let result = (|| {
            let timestamp = timestamp(path, time)?;
            let Some(&topic) = self.file.topic_indexes.get(&topic_id) else {
                return Err(BagError::corrupt(
                    path,
                    0,
                    format!("message {id} names topic_id {topic_id}, which the topics table lacks"),
                ));
            };
            Ok(SqliteMessage {
                topic,
                timestamp,
                data,
            })
        })();
        if result.is_err() {
            self.buffer.clear();
            self.exhausted = true;
        }
        Some(result)
    }
}
