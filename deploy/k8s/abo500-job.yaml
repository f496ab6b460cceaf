# One shard of graphs/abo500.ron per completion index; every pod shares one cache in a bucket.
# After it completes, run the gather (abo500-gather.yaml):
#   kubectl apply -f deploy/k8s/abo500-job.yaml
#   kubectl wait --for=condition=complete job/n2p-abo500-shards --timeout=24h
#   kubectl apply -f deploy/k8s/abo500-gather.yaml
# Fill in the image, the bucket and the dataset volume. Credentials: a service account with a
# web-identity role (IRSA, workload identity), or AWS_* variables from a Secret; never this file.
apiVersion: batch/v1
kind: Job
metadata:
  name: n2p-abo500-shards
spec:
  completionMode: Indexed
  completions: 10
  parallelism: 10
  # Each index is retried on its own, and only for the retryable exit code (rules below).
  backoffLimitPerIndex: 3
  podFailurePolicy:
    rules:
      # n2p exits 4 when running again may succeed (unreachable cache endpoint, 429 or 5xx from a
      # provider): counted against backoffLimitPerIndex and retried. Any other failure (a graph
      # error, a node that failed for good) fails the index at once.
      - action: FailIndex
        onExitCodes:
          containerName: n2p
          operator: NotIn
          values: [0, 4]
      # A pod evicted or preempted did nothing wrong: retry without counting it.
      - action: Ignore
        onPodConditions:
          - type: DisruptionTarget
  template:
    spec:
      restartPolicy: Never
      serviceAccountName: n2p
      containers:
        - name: n2p
          image: YOUR-REGISTRY/n2p:latest
          # --shard auto reads JOB_COMPLETION_INDEX (set by Kubernetes) and N2P_SHARD_COUNT.
          command: ["n2p", "graph", "run", "$(N2P_GRAPH)", "--shard", "auto", "--keep-going", "--set", "dataset=$(DATASET)"]
          env:
            - name: N2P_SHARD_COUNT
              value: "10"
            - name: N2P_CACHE
              value: "s3://YOUR-BUCKET/n2p-cache"
            - name: N2P_GRAPH
              value: "graphs/abo500.ron"
            - name: DATASET
              value: "/data/abo500"
          resources:
            limits:
              nvidia.com/gpu: 1
          volumeMounts:
            - name: dataset
              mountPath: /data
              readOnly: true
      volumes:
        - name: dataset
          persistentVolumeClaim:
            claimName: abo500
