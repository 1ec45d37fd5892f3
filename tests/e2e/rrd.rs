//! Reading a `.rrd` back with Rerun's own dataframe API, for the logger's tests: which
//! entities a recording has, and one entity's values per tick (scalars, texts, or any
//! component's batch read by the caller).

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use rerun::dataframe::external::arrow::array::{Array, AsArray, RecordBatch};
use rerun::dataframe::external::arrow::datatypes::{DataType, Float64Type, Int64Type};
use rerun::dataframe::{
    ChunkStoreConfig, EntityPath, EntityPathFilter, QueryEngine, QueryExpression, StorageEngine,
    StoreKind, TimelineName, ViewContentsSelector,
};

/// The data store of one recording in a file, plus what else the file holds.
pub struct Recording {
    engine: QueryEngine<StorageEngine>,
    pub recording_id: String,
    pub application_id: String,
    /// Whether the file also carries a blueprint (the dashboards).
    pub has_blueprint: bool,
}

impl Recording {
    /// Opens the only recording in `path` (panics if there is not exactly one).
    pub fn open(path: &Path) -> Self {
        let stores = QueryEngine::from_rrd_filepath(&ChunkStoreConfig::DEFAULT, path)
            .unwrap_or_else(|e| panic!("cannot read {}: {e:#}", path.display()));
        let has_blueprint = stores.keys().any(|id| id.kind() == StoreKind::Blueprint);
        let mut recordings: Vec<_> = stores
            .into_iter()
            .filter(|(id, _)| id.kind() == StoreKind::Recording)
            .collect();
        assert_eq!(recordings.len(), 1, "one recording in {}", path.display());
        let (id, engine) = recordings.remove(0);
        Self {
            engine,
            recording_id: id.recording_id().to_string(),
            application_id: id.application_id().to_string(),
            has_blueprint,
        }
    }

    /// Every entity path with data.
    pub fn entities(&self) -> BTreeSet<String> {
        self.engine
            .iter_entity_paths_sorted(&EntityPathFilter::all())
            .map(|p| p.to_string())
            .collect()
    }

    /// The record batches of `entity` on the `tick` timeline.
    fn batches(&self, entity: &str) -> Vec<RecordBatch> {
        let query = QueryExpression {
            view_contents: Some(ViewContentsSelector(BTreeMap::from([(
                EntityPath::from(entity),
                None,
            )]))),
            filtered_index: Some(TimelineName::from("tick")),
            ..Default::default()
        };
        self.engine.query(query).into_batch_iter().collect()
    }

    /// Rows of `entity` as (tick, sim_time [ns], cell of the component whose column name ends
    /// with `component`), in tick order.
    fn rows<T>(
        &self,
        entity: &str,
        component: &str,
        mut cell: impl FnMut(&dyn Array, usize) -> Option<T>,
    ) -> Vec<(i64, i64, T)> {
        let mut rows = Vec::new();
        for batch in self.batches(entity) {
            let schema = batch.schema();
            let find = |pred: &dyn Fn(&str) -> bool| {
                schema
                    .fields()
                    .iter()
                    .position(|f| pred(f.name()))
                    .unwrap_or_else(|| {
                        let names: Vec<&String> =
                            schema.fields().iter().map(|f| f.name()).collect();
                        panic!("{entity}: no such column among {names:?}")
                    })
            };
            let tick = batch
                .column(find(&|n| n == "tick"))
                .as_primitive::<Int64Type>()
                .clone();
            let time_col = batch.column(find(&|n| n == "sim_time"));
            let times: Vec<i64> = match time_col.data_type() {
                DataType::Duration(_) => {
                    let cast = rerun::dataframe::external::arrow::compute::cast(
                        time_col,
                        &DataType::Int64,
                    )
                    .unwrap();
                    cast.as_primitive::<Int64Type>().values().to_vec()
                }
                _ => time_col.as_primitive::<Int64Type>().values().to_vec(),
            };
            let values = batch
                .column(find(&|n| n.ends_with(component)))
                .as_list::<i32>()
                .clone();
            for (row, nanos) in times.iter().enumerate() {
                if values.is_null(row) {
                    continue;
                }
                let list = values.value(row);
                if let Some(v) = cell(list.as_ref(), 0) {
                    rows.push((tick.value(row), *nanos, v));
                }
            }
        }
        rows.sort_by_key(|r| r.0);
        rows
    }

    /// The scalars of `entity` by tick; panics if a tick has more than one row.
    pub fn scalars(&self, entity: &str) -> BTreeMap<i64, (i64, f64)> {
        let rows = self.rows(entity, ":scalars", |a, i| {
            (a.len() > i).then(|| a.as_primitive::<Float64Type>().value(i))
        });
        let mut out = BTreeMap::new();
        for (tick, nanos, v) in rows {
            assert!(
                out.insert(tick, (nanos, v)).is_none(),
                "{entity}: tick {tick} logged twice"
            );
        }
        out
    }

    /// Every row of one component of `entity` (the column whose name ends with `component`,
    /// e.g. `Transform3D:translation`) with its tick, in tick order: `read` gets the row's
    /// batch, which may be empty (a cleared arrow).
    pub fn batches_of<T>(
        &self,
        entity: &str,
        component: &str,
        mut read: impl FnMut(&dyn Array) -> T,
    ) -> Vec<(i64, T)> {
        self.rows(entity, component, |a, _| Some(read(a)))
            .into_iter()
            .map(|(tick, _, v)| (tick, v))
            .collect()
    }

    /// The texts of `entity` (a text log or document), with their ticks.
    pub fn texts(&self, entity: &str) -> Vec<(i64, String)> {
        self.rows(entity, ":text", |a, i| {
            (a.len() > i).then(|| a.as_string::<i32>().value(i).to_owned())
        })
        .into_iter()
        .map(|(tick, _, text)| (tick, text))
        .collect()
    }
}
