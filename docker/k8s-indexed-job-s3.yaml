# The Indexed Job of k8s-indexed-job.yaml writing to a bucket instead of a volume: pod i renders shards
# i, i + N, i + 2N, ... and uploads each one as it completes (its manifest last), so the training cluster
# can read shards from s3://vapo-train/lm-pbr/run-1 while the job runs. Credentials come from the Secret
# (AWS_ACCESS_KEY_ID, AWS_SECRET_ACCESS_KEY, AWS_REGION; AWS_ENDPOINT and AWS_ALLOW_HTTP for MinIO, Ceph
# or another S3-compatible store), or from the pod's IAM role (IRSA); never from the spec. Shards are
# staged in the emptyDir /scratch before upload. A retried pod skips the shards whose manifest verifies in
# the bucket. tests/scale_out.rs runs the `command` below locally for every index against a local S3 server.
apiVersion: batch/v1
kind: Job
metadata:
  name: vapo-synth-render-s3
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  backoffLimitPerIndex: 3
  template:
    spec:
      restartPolicy: Never
      securityContext: { runAsNonRoot: true, runAsUser: 10001, runAsGroup: 10001 }
      containers:
        - name: batch
          image: vapo-synth:latest
          command: ["vapo-synth", "batch", "/jobs/job.json", "--out", "s3://vapo-train/lm-pbr/run-1", "--workers", "4", "--scratch", "/scratch"]
          envFrom:
            - secretRef: { name: vapo-synth-s3 }
          resources:
            limits:
              nvidia.com/gpu: 1
          volumeMounts:
            - { name: jobs, mountPath: /jobs, readOnly: true }
            - { name: scratch, mountPath: /scratch }
      volumes:
        - name: jobs
          configMap: { name: vapo-synth-job }
        - name: scratch
          # A shard at a time (chunk_size images), plus the job's models and cards.
          emptyDir: { sizeLimit: 20Gi }
