# The gather after abo500-job.yaml has completed: finds every item in the shared cache and only
# computes what reads them all (the metrics table, the summary page).
apiVersion: batch/v1
kind: Job
metadata:
  name: n2p-abo500-gather
spec:
  backoffLimit: 3
  podFailurePolicy:
    rules:
      - action: FailJob
        onExitCodes:
          containerName: n2p
          operator: NotIn
          values: [0, 4]
  template:
    spec:
      restartPolicy: Never
      serviceAccountName: n2p
      containers:
        - name: n2p
          image: YOUR-REGISTRY/n2p:latest
          command: ["n2p", "graph", "run", "$(N2P_GRAPH)", "--keep-going", "--set", "dataset=$(DATASET)"]
          env:
            - name: N2P_CACHE
              value: "s3://YOUR-BUCKET/n2p-cache"
            - name: N2P_GRAPH
              value: "graphs/abo500.ron"
            - name: DATASET
              value: "/data/abo500"
          volumeMounts:
            - name: dataset
              mountPath: /data
              readOnly: true
      volumes:
        - name: dataset
          persistentVolumeClaim:
            claimName: abo500
