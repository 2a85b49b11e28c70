//! Studies: their rows and their finished cells (settings and paired tests). A study's cells
//! are evaluations (see `evaluations.rs`) and its M-1 weights are runs of its job.

use serde_json::Value;
use sqlx::sqlite::SqliteRow;
use sqlx::Row;

use super::{parse, typed_json, Store, StoreError};
use crate::domain::study::StudyParams;
use crate::domain::{JobId, JobSpec, JobStatus, StudyId};

/// A stored study with its job's status and parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct StudyRecord {
    pub id: StudyId,
    pub job_id: JobId,
    pub name: String,
    pub status: JobStatus,
    pub params: StudyParams,
    pub created_at: String,
}

/// A finished cell's setting and paired tests (JSON).
#[derive(Clone, Debug, PartialEq)]
pub struct StudyCellRecord {
    pub cell: usize,
    pub setting: Value,
    pub paired: Value,
}

const STUDY_COLUMNS: &str = "s.id, s.job_id, s.name, s.created_at, j.status, j.spec";

fn study_from_row(row: &SqliteRow) -> Result<StudyRecord, StoreError> {
    let id = StudyId(row.try_get("id")?);
    let params = match typed_json::<JobSpec>(row, "spec", format!("study {id}"))? {
        JobSpec::Study(params) => params,
        other => return Err(StoreError::Corrupt(format!("study {id} belongs to a {} job", other.kind()))),
    };
    Ok(StudyRecord {
        id,
        job_id: JobId(row.try_get("job_id")?),
        name: row.try_get("name")?,
        status: parse(row.try_get::<&str, _>("status")?)?,
        params,
        created_at: row.try_get("created_at")?,
    })
}

impl Store {
    pub async fn study(&self, id: StudyId) -> Result<Option<StudyRecord>, StoreError> {
        let row = sqlx::query(&format!(
            "SELECT {STUDY_COLUMNS} FROM studies s JOIN jobs j ON j.id = s.job_id WHERE s.id = ?"
        ))
        .bind(id.0)
        .fetch_optional(&self.pool)
        .await?;
        row.as_ref().map(study_from_row).transpose()
    }

    pub async fn study_of_job(&self, job_id: JobId) -> Result<Option<StudyRecord>, StoreError> {
        let row = sqlx::query(&format!(
            "SELECT {STUDY_COLUMNS} FROM studies s JOIN jobs j ON j.id = s.job_id WHERE s.job_id = ?"
        ))
        .bind(job_id.0)
        .fetch_optional(&self.pool)
        .await?;
        row.as_ref().map(study_from_row).transpose()
    }

    /// Studies newest first, after the cursor id.
    pub async fn studies(&self, limit: u32, before: Option<StudyId>) -> Result<Vec<StudyRecord>, StoreError> {
        let rows = sqlx::query(&format!(
            "SELECT {STUDY_COLUMNS} FROM studies s JOIN jobs j ON j.id = s.job_id WHERE s.id < ? ORDER BY s.id DESC LIMIT ?"
        ))
        .bind(before.map_or(i64::MAX, |b| b.0))
        .bind(i64::from(limit))
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(study_from_row).collect()
    }

    /// The finished cells of a study, in cell order.
    pub async fn study_cells(&self, study_id: StudyId) -> Result<Vec<StudyCellRecord>, StoreError> {
        let rows = sqlx::query("SELECT cell, setting, paired FROM study_cells WHERE study_id = ? ORDER BY cell")
            .bind(study_id.0)
            .fetch_all(&self.pool)
            .await?;
        rows.iter()
            .map(|r| {
                Ok(StudyCellRecord {
                    cell: r.try_get::<i64, _>("cell")? as usize,
                    setting: serde_json::from_str(r.try_get::<&str, _>("setting")?)?,
                    paired: serde_json::from_str(r.try_get::<&str, _>("paired")?)?,
                })
            })
            .collect()
    }
}
