# A sharded encode on Kubernetes without Python: an Indexed Job runs `plf-eval encode --shard
# $JOB_COMPLETION_INDEX/16` once per index (each pod sees its index in JOB_COMPLETION_INDEX),
# retrying a failed index up to 3 times; then a second Job merges the parts. Both mount the
# same volume, holding the input (here a capture folder), the parts and the output. The image
# is any image with the plf-eval binary on its PATH (built from this repository). Apply the
# first, wait for it (kubectl wait --for=condition=complete job/plf-encode-shards), then the
# second. The shard count (16) appears in `completions`, `parallelism` and `--shard`.
apiVersion: batch/v1
kind: Job
metadata:
  name: plf-encode-shards
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 16
  backoffLimitPerIndex: 3
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: encode
          image: registry.example.org/plf-eval:0.1.0
          command: ["sh", "-c"]
          args:
            - >-
              plf-eval encode /data/capture --no-manifest --backend sh:4:2560 -O quantize=q8
              --shard "${JOB_COMPLETION_INDEX}/16"
              -o "/data/parts/shard-${JOB_COMPLETION_INDEX}.plfpart" --quiet
          resources:
            requests: {cpu: "4", memory: 4Gi}
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: plf-data}
---
apiVersion: batch/v1
kind: Job
metadata:
  name: plf-encode-merge
spec:
  backoffLimit: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: registry.example.org/plf-eval:0.1.0
          command: ["sh", "-c"]
          args:
            - plf-eval merge /data/parts/shard-*.plfpart --compress zstd -o /data/capture.plf
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: plf-data}
