# A Kubernetes Indexed Job running `vapo-synth batch`: pod i gets JOB_COMPLETION_INDEX=i and renders shards
# i, i + N, i + 2N, ... of the job into the shared volume. Pods may run in any order, fail and be retried:
# every shard derives from (seed, scene index) and is skipped once its manifest verifies, so the output is
# the same bytes as one `batch` run. tests/scale_out.rs runs the `command` below locally for every index.
apiVersion: batch/v1
kind: Job
metadata:
  name: vapo-synth-render
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  backoffLimitPerIndex: 3
  template:
    spec:
      restartPolicy: Never
      # The image runs as the non-root user vapo (uid 10001); fsGroup makes the output volume writable.
      securityContext: { runAsNonRoot: true, runAsUser: 10001, runAsGroup: 10001, fsGroup: 10001 }
      containers:
        - name: batch
          image: vapo-synth:latest
          command: ["vapo-synth", "batch", "/jobs/job.json", "--out", "/out", "--workers", "4"]
          resources:
            limits:
              nvidia.com/gpu: 1
          volumeMounts:
            - { name: jobs, mountPath: /jobs, readOnly: true }
            - { name: out, mountPath: /out }
      volumes:
        - name: jobs
          configMap: { name: vapo-synth-job }
        - name: out
          persistentVolumeClaim: { claimName: vapo-synth-out }
