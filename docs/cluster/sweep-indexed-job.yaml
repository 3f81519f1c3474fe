# A sweep as a Kubernetes Indexed Job: each pod runs one shard (JOB_COMPLETION_INDEX of
# --shards, which must equal `completions`), all into one shared volume; then merge:
#
#   kubectl apply -f docs/cluster/sweep-indexed-job.yaml
#   kubectl wait --for=condition=complete job/clusterspace-sweep --timeout=2h
#   kubectl run merge --rm -it --image=<your clusterspace image> --overrides=... -- \
#       clusterspace sweep merge /sweep/out
#
# A failed pod is retried by the Job (backoffLimitPerIndex): the runs it had finished are
# skipped. The image is yours: any image with the `clusterspace` binary (`cargo install
# --path .` in a Rust image, say). The volume holds the sweep file and its scene where the
# sweep file's `scene:` path finds it (here /sweep/sweeps/ and /sweep/scenes/, as in the
# repository).
apiVersion: batch/v1
kind: Job
metadata:
  name: clusterspace-sweep
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 16
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: sweep
          image: registry.example.org/clusterspace:latest
          command:
            - clusterspace
            - sweep
            - /sweep/sweeps/iv_b_gain_exponent.ron
            - --out
            - /sweep/out
            - --shards
            - "16"
          resources:
            requests:
              cpu: "8"
          volumeMounts:
            - name: sweep
              mountPath: /sweep
      volumes:
        - name: sweep
          persistentVolumeClaim:
            claimName: clusterspace-sweep
