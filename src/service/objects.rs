//! Uploaded objects (`POST /v1/objects`, `DELETE /v1/objects/{id}`): stored content-addressed in
//! `DATA/objects`, recorded in the store.

use super::error::{internal, InternalIo};
use super::{Service, ServiceError};

impl Service {
    /// Stores an uploaded object: one file (`name`, bytes) or the members of a tar bundle. Returns the
    /// object's id, its mesh file, and whether it was new.
    pub fn upload_object(
        &self,
        files: Vec<(String, Vec<u8>)>,
    ) -> Result<(String, String, bool), ServiceError> {
        self.check_free_space()?;
        let _slot = self.uploads_running.take("uploads")?;
        let size: u64 = files.iter().map(|f| f.1.len() as u64).sum();
        let n = files.len() as u64;
        let (id, mesh, new) =
            crate::objects::bundle::store_bundle(&self.objects_dir(), &files, &self.config.limits)
                .map_err(|e| ServiceError::Invalid {
                    field: e.file,
                    message: e.message,
                })?;
        self.store()
            .add_object(&id, &mesh, n, size)
            .map_err(internal)?;
        Ok((id, mesh, new))
    }

    /// Deletes an uploaded object that no queued or running job uses, with its files.
    pub fn delete_object(&self, id: &str) -> Result<(), ServiceError> {
        let dir = crate::objects::bundle::stored_mesh_dir(&self.objects_dir(), id)
            .ok_or_else(|| ServiceError::NotFound(format!("no uploaded object {id}")))?;
        let s = self.store();
        if s.object_in_use(id).map_err(internal)? {
            return Err(ServiceError::Conflict {
                field: "id".into(),
                message: format!("object {id} is used by a queued or running job"),
            });
        }
        s.delete_object(id).map_err(internal)?;
        crate::util::atomic::remove_path(&dir)
            .map_err(|e| internal(InternalIo::new(dir.display(), e)))?;
        let _ = crate::util::atomic::sync_dir(&self.objects_dir());
        Ok(())
    }
}
